"""Learning-curve plots from a run directory's metrics (mean +- std over seeds)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np


def curves(rows: list[dict[str, Any]], key: str, group: str = "setting") -> dict[Any, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``{setting: (env_steps, mean, std)}`` of metric ``key`` over runs, skipping missing values."""
    by: dict[Any, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in rows:
        v = r.get(key)
        if v is not None:
            by[r.get(group, 0)][r["env_steps"]].append(v)
    out = {}
    for g, d in by.items():
        xs = np.array(sorted(d))
        vals = [np.array(d[x]) for x in xs]
        out[g] = (xs, np.array([v.mean() for v in vals]), np.array([v.std() for v in vals]))
    return out


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the file-only Agg backend (imported on first use: plotting is optional)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def learning_curve(rows: list[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    series = [("train/episode_return", "train (rollouts)", "C0"), ("eval_train/return", "eval: train levels", "C1"),
              ("eval_test/return", "eval: held-out levels", "C2")]
    for key, label, color in series:
        for g, (x, m, s) in curves(rows, key).items():
            if len(x) == 0:
                continue
            name = label if g in (0, None) else f"{label} [{g}]"
            ax.plot(x, m, color=color, label=name, marker="o" if key.startswith("eval") and len(x) < 30 else None, ms=3)
            ax.fill_between(x, m - s, m + s, color=color, alpha=0.2)
    ax.set_xlabel("environment steps per run")
    ax.set_ylabel("episode return")
    n = len({r.get("run") for r in rows})
    ax.set_title(title or f"mean ± std over {n} run(s)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:  # nothing logged yet (no episode ended): an empty plot, no legend
        ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
