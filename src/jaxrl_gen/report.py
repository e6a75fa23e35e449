"""``python -m jaxrl_gen.report RUN_DIR...``: aggregate runs and sweeps over seeds.

For each setting (a sweep's settings, or each plain run directory) it takes every run's final
score (the mean of the last ``--last`` evaluations of ``--metric``) and reports mean, median, std
and the interquartile mean with a stratified-bootstrap 95% confidence interval (rliable), as a
Markdown table (``report.md``) and PNG plots (``curves.png``: mean +- std over seeds;
``final_scores.png``: IQM with its interval per setting). With ``--baseline DIR`` scores are also
given normalised by the baseline's mean score on the same environment, in percent, as in the
thesis's PPO-normalised tables. The best setting (highest IQM) is printed.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from jaxrl_gen.config import bonus_parts
from jaxrl_gen.plots import curves, pyplot
from jaxrl_gen.rundir import read_config_dict, read_metrics, sweep_parts

METRICS = ("eval_test/return", "eval_train/return", "train/episode_return", "eval_test/success", "eval_train/success")


def params_label(params: dict[str, Any], bonus: str = "none") -> str:
    """A sweep setting named by its swept values: ``lr=0.0003, ent_coef=0.01`` (``default`` if none).
    In a program of several bonuses (``bonus``, e.g. ``ride+icm``) a swept ``coefs.bonus_pick`` reads
    as the bonus it picks: ``bonus=icm``."""
    parts = bonus_parts(bonus)

    def one(k: str, v: Any) -> str:
        if k == "coefs.bonus_pick" and len(parts) > 1 and 0 <= int(v) < len(parts):
            return f"bonus={parts[int(v)]}"
        return f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"

    return ", ".join(one(k, v) for k, v in params.items()) or "default"


def load(dirs: list[Path]) -> list[dict[str, Any]]:
    """Rows of every run, each tagged with ``group`` (a setting label) and ``task`` (the env)."""
    rows = []
    for d in dirs:
        if (d / "sweep.json").exists():
            meta = json.loads((d / "sweep.json").read_text())
            parts = sweep_parts(d)
            settings = meta["settings"]
        elif (d / "config.json").exists():
            parts, settings = [d], None
        else:
            raise FileNotFoundError(f"{d} is neither a run directory nor a sweep directory")
        prefix = f"{d.name}: " if len(dirs) > 1 else ""
        for part in parts:
            cfg, _ = read_config_dict(part)
            for r in read_metrics(part):
                s = r.get("setting", 0)
                label = params_label(settings[s], cfg.get("bonus", "none")) if settings else f"{cfg['algo']}"
                rows.append({**r, "group": prefix + label, "task": cfg["env"], "source": str(d)})
    return rows


def final_scores(rows: list[dict[str, Any]], metric: str, last: int) -> dict[str, dict[str, list[float]]]:
    """``{group: {task: [score per run]}}``; a run's score is its mean over its last evaluations."""
    per_run: dict[tuple, list[tuple[int, float]]] = defaultdict(list)
    for r in rows:
        if r.get(metric) is not None:
            per_run[(r["group"], r["task"], r["source"], r.get("setting", 0), r.get("seed", r.get("run")))].append(
                (r["update"], r[metric]))
    out: dict[str, dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (g, task, *_), vals in per_run.items():
        vals.sort()
        out[g][task].append(float(np.mean([v for _, v in vals[-last:]])))
    return out


def aggregate(scores: dict[str, dict[str, list[float]]], reps: int = 2000, seed: int = 0) -> dict[str, dict[str, Any]]:
    """Mean, median, std and IQM (stratified bootstrap 95% CI over runs, per task) per group."""
    from rliable import library as rly
    from rliable import metrics as rm

    np.random.seed(seed)  # rliable draws with numpy's global generator
    mats = {}
    for g, by_task in scores.items():
        n = min(len(v) for v in by_task.values())
        mats[g] = np.stack([np.asarray(v[:n]) for v in by_task.values()], axis=1)  # [runs, tasks]
    fn = lambda x: np.array([rm.aggregate_mean(x), rm.aggregate_median(x), rm.aggregate_iqm(x)])
    point, ci = rly.get_interval_estimates(mats, fn, reps=reps)
    return {g: {"runs": int(m.shape[0]), "tasks": int(m.shape[1]), "mean": float(point[g][0]),
                "median": float(point[g][1]), "iqm": float(point[g][2]), "std": float(m.std()),
                "iqm_lo": float(ci[g][0, 2]), "iqm_hi": float(ci[g][1, 2])} for g, m in mats.items()}


def normalise(scores: dict[str, dict[str, list[float]]], base: dict[str, dict[str, list[float]]]) -> dict:
    """Scores in percent of the baseline's mean score on the same task."""
    ref: dict[str, list[float]] = defaultdict(list)
    for by_task in base.values():
        for t, v in by_task.items():
            ref[t] += v
    out: dict[str, dict[str, list[float]]] = {}
    for g, by_task in scores.items():
        missing = [t for t in by_task if t not in ref]
        if missing:
            raise ValueError(f"the baseline has no runs on {missing}")
        out[g] = {t: [100.0 * x / np.mean(ref[t]) if np.mean(ref[t]) != 0 else float("nan") for x in v]
                  for t, v in by_task.items()}
    return out


def _table(title: str, agg: dict[str, dict[str, Any]], unit: str = "") -> str:
    lines = [f"### {title}", "", "| setting | runs x tasks | mean | median (of task means) | std | IQM [95% CI] |", "|---|---|---|---|---|---|"]
    for g, a in sorted(agg.items(), key=lambda kv: -kv[1]["iqm"]):
        lines.append(f"| {g} | {a['runs']}x{a['tasks']} | {a['mean']:.3f}{unit} | {a['median']:.3f}{unit} | "
                     f"{a['std']:.3f} | {a['iqm']:.3f} [{a['iqm_lo']:.3f}, {a['iqm_hi']:.3f}]{unit} |")
    return "\n".join(lines) + "\n"


def plot(rows, metric: str, agg: dict[str, dict[str, Any]], out: Path) -> list[Path]:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for i, (g, (x, m, s)) in enumerate(sorted(curves(rows, metric, group="group").items())):
        ax.plot(x, m, label=g, color=f"C{i % 10}")
        ax.fill_between(x, m - s, m + s, color=f"C{i % 10}", alpha=0.18)
    ax.set_xlabel("environment steps per run")
    ax.set_ylabel(metric)
    ax.set_title(f"{metric}: mean ± std over seeds")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    p1 = out / "curves.png"
    fig.savefig(p1, dpi=100)
    plt.close(fig)
    names = sorted(agg, key=lambda g: agg[g]["iqm"])
    fig, ax = plt.subplots(figsize=(7, 0.45 * len(names) + 1.5))
    iqm = np.array([agg[g]["iqm"] for g in names])
    err = np.array([[agg[g]["iqm"] - agg[g]["iqm_lo"] for g in names], [agg[g]["iqm_hi"] - agg[g]["iqm"] for g in names]])
    ax.barh(range(len(names)), iqm, xerr=err, color="C0", alpha=0.8, capsize=3)
    ax.set_yticks(range(len(names)), names, fontsize=7)
    ax.set_xlabel(f"final {metric} (IQM, 95% bootstrap CI)")
    ax.grid(alpha=0.3, axis="x")
    fig.tight_layout()
    p2 = out / "final_scores.png"
    fig.savefig(p2, dpi=100)
    plt.close(fig)
    return [p1, p2]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m jaxrl_gen.report", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("dirs", nargs="+", type=Path, metavar="RUN_DIR", help="run or sweep directories")
    p.add_argument("--metric", default="eval_test/return", help=f"score to rank by (e.g. {', '.join(METRICS)})")
    p.add_argument("--last", type=int, default=1, help="evaluations averaged into a run's final score")
    p.add_argument("--baseline", type=Path, nargs="+", help="run/sweep directories to normalise by (e.g. PPO)")
    p.add_argument("--out", type=Path, help="where report.md and the plots go (default: the first RUN_DIR)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    a = p.parse_args(argv)
    try:
        rows = load(a.dirs)
        base_rows = load(a.baseline) if a.baseline else []
    except FileNotFoundError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if a.last < 1:
        print("error: --last must be >= 1", file=sys.stderr)
        return 2
    present = {k for r in rows for k, v in r.items() if v is not None}
    if a.metric not in present:
        print(f"error: no values of metric {a.metric!r}; available: {', '.join(sorted(k for k in present if '/' in k))}",
              file=sys.stderr)
        return 2
    out = a.out or a.dirs[0]
    out.mkdir(parents=True, exist_ok=True)
    md = [f"# Report: {', '.join(str(d) for d in a.dirs)}", "",
          f"Final score = mean of the last {a.last} evaluation(s) per run; IQM with stratified bootstrap "
          f"({a.reps} resamples, rliable).", ""]
    agg_main = None
    for metric in dict.fromkeys([a.metric, "eval_train/return", "eval_test/return"]):
        sc = final_scores(rows, metric, a.last)
        if not sc:
            continue
        agg = aggregate(sc, a.reps)
        agg_main = agg if metric == a.metric else agg_main
        md.append(_table(metric, agg))
        if base_rows:
            bs = final_scores(base_rows, metric, a.last)
            if bs:
                md.append(_table(f"{metric}, normalised by the baseline (%)", aggregate(normalise(sc, bs), a.reps)))
    best = max(agg_main, key=lambda g: agg_main[g]["iqm"])
    md.append(f"**Best setting by IQM of {a.metric}: {best}** ({agg_main[best]['iqm']:.3f})\n")
    plots = plot(rows, a.metric, agg_main, out)
    md += [f"![{p.stem}]({p.name})" for p in plots]
    (out / "report.md").write_text("\n".join(md) + "\n")
    print("\n".join(md[:-len(plots)]))
    print(f"best setting: {best}\nreport: {out / 'report.md'} (plots: {', '.join(p.name for p in plots)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
