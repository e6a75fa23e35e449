"""Distinct states per episode and goal reaches of several runs over the same frame windows.

Usage: python experiments/distinct_windows.py LABEL=DIR [LABEL=DIR ...] [--edges 0 166667 ... 2000000]

DIR holds ``metrics.jsonl`` or ``metrics.jsonl.gz``. Per window, a cell is the mean of the logged
``*/distinct_states`` rows (all seeds of setting 0) and, in brackets, the goal reaches
(``train/success`` x ``train/episodes``). Prints a markdown table (ride.md's N12-S10 ratio runs).
"""
from __future__ import annotations

import argparse
from typing import Any

from jaxrl_gen.rundir import read_metrics

EDGES = [0, 166_667, 333_333, 500_000, 666_667, 1_000_000, 1_333_333, 1_666_667, 2_000_000]


def _cell(rows: list[dict[str, Any]], key: str | None, lo: int, hi: int) -> str:
    w = [r for r in rows if lo < r["env_steps"] <= hi]
    d = [r[key] for r in w if key and r.get(key) is not None]
    hits = sum(r["train/success"] * r["train/episodes"] for r in w
               if r.get("train/success") is not None and r.get("train/episodes"))
    return f"{sum(d) / len(d):.0f} ({hits:.0f})" if d else "-"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", metavar="LABEL=DIR")
    p.add_argument("--edges", nargs="+", type=int, default=EDGES, help="window edges in frames per seed")
    a = p.parse_args()
    if len(a.edges) < 2 or sorted(a.edges) != a.edges:
        p.error("--edges needs at least two increasing frame counts")
    spans = list(zip(a.edges, a.edges[1:]))
    print("| run | " + " | ".join(f"{lo / 1e6:.2f}-{hi / 1e6:.2f}M" for lo, hi in spans) + " |")
    print("|---|" + "---|" * len(spans))
    for spec in a.runs:
        if "=" not in spec:
            p.error(f"{spec!r}: expected LABEL=DIR")
        label, d = spec.split("=", 1)
        rows = [r for r in read_metrics(d) if r.get("setting", 0) == 0]
        if not rows:
            p.error(f"{d}: no metrics.jsonl(.gz) rows")
        key = next((k for r in rows for k in r if k.endswith("/distinct_states")), None)
        print(f"| {label} | " + " | ".join(_cell(rows, key, lo, hi) for lo, hi in spans) + " |")


if __name__ == "__main__":
    main()
