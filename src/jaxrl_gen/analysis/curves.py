"""Learning curves and run summaries of exploration runs, from their ``metrics.jsonl`` (thesis Fig. 5.2-5.5).

Learning curves of several runs::

    python -m jaxrl_gen.analysis.exploration curves RUN_DIR [RUN_DIR ...] [--out DIR]
                                             [--metric train/success] [--smooth 1] [--labels A B ...]

reads each run directory's ``metrics.jsonl`` (one method per directory, its seeds as the runs in
it) and writes ``DIR/curves.png`` (+ ``curves.json``): the metric against environment frames per
run, mean +- std over the seeds that logged a value there (updates where no episode ended log
none), one line per directory labelled ``bonus (algo)`` from its config;
and, where the runs log it, a second panel with the distinct states per episode
(``<bonus>/distinct_states``, Fig. 5.5). ``--smooth K`` averages each seed over its last ``K``
logged points first; ``--episodes E`` instead takes the thesis's rolling mean over each seed's last
``E`` finished episodes (logs weighted by ``train/episodes``, no point before the first ``E``). ``--metric
bonus/KEY`` plots each run's own bonus's ``KEY`` (``ride/impact`` for a RIDE run), as in ``summary`` and
``stretches``. A directory literally named ``curves`` must be passed as ``./curves``.

What sparse-reward runs did, as one markdown table::

    python -m jaxrl_gen.analysis.exploration summary RUN_DIR [RUN_DIR ...] [--labels A B ...] [--windows 8] [--frames F]

prints per directory the frames per seed, goal reaches over all training episodes (in ``--windows``
equal spans of frames, or of the first ``--frames`` per seed, and per seed), distinct states per episode early / midway / late, and each
seed's last evaluation success (:func:`run_summary`), one row per setting of a sweep directory. Directories named ``curves`` or ``summary``
must be passed as ``./curves``, ``./summary``. For ``curves``, ``summary`` and ``stretches`` a sweep's folder
(``sweep.json`` and its ``part-*/``) stands for its parts, labelled with the sweep's name.

Runs compared over the same stretches of frames, as one markdown table::

    python -m jaxrl_gen.analysis.exploration stretches RUN_DIR [RUN_DIR ...] --edges 0 1M 3M 8M 20M
                                             [--metrics loss/entropy bonus/impact ...] [--labels A B ...]
                                             [--per-seed]

prints, per stretch between consecutive edges, each run's goal reaches and the mean of each metric
(:func:`stretch_means`), one row per metric and run (``--per-seed``: and per seed of a directory).

:func:`learning_curves`, :func:`summary_markdown` and :func:`stretches_markdown` are the same as functions.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from jaxrl_gen.config import bonus_parts, picked_bonus
from jaxrl_gen.plots import pyplot


def run_config(path: Path) -> dict[str, Any]:
    """The training config a run directory was made with (``config.json``'s ``config``)."""
    from jaxrl_gen.rundir import read_config_dict

    return read_config_dict(path)[0]


def _metrics(path: Path) -> list[dict[str, Any]]:
    from jaxrl_gen.rundir import read_metrics

    if not any((path / n).exists() for n in ("metrics.jsonl", "metrics.jsonl.gz")):
        raise FileNotFoundError(f"{path}: no metrics.jsonl or metrics.jsonl.gz")
    return read_metrics(path)


def _expand_sweeps(run_dirs: Sequence[str | Path]) -> list[tuple[Path, str]]:
    """``(run directory, default label)`` per run directory, with a sweep's folder (``sweep.json`` beside its
    ``part-*/`` programs) standing for its parts: labelled with the sweep's name, ``SWEEP/part-001`` where it has
    several."""
    from jaxrl_gen.rundir import sweep_parts

    out = []
    for d in map(Path, run_dirs):
        parts = sweep_parts(d)
        if not parts:
            out.append((d, d.name))
        out.extend((p, f"{d.name}/{p.name}" if len(parts) > 1 else d.name) for p in parts)
    return out


def _num(v: Any) -> float | None:
    """``v`` as a float, or None where it was not logged (None or NaN)."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def per_seed(rows: list[dict[str, Any]], key: str, smooth: int = 1,
             episodes: int = 0) -> dict[Any, dict[Any, tuple[np.ndarray, np.ndarray]]]:
    """``{setting: {run: (env_steps, values)}}``: metric ``key`` of each run (seed), sorted by
    ``env_steps`` and smoothed over its last ``smooth`` logged values; or, with ``episodes`` E > 0,
    the thesis's rolling mean over the last E finished episodes (each logged value is a mean over
    ``train/episodes`` episodes; whole logs are taken until they hold E, a log without episodes
    repeats the last mean, and points before the first E episodes are dropped, so a few lucky early
    episodes do not count as a solved task; a run that logs no ``train/episodes`` counts each
    logged value as one episode)."""
    by: dict[Any, dict[Any, list[tuple[int, float, float]]]] = {}
    for r in rows:
        v = r.get(key)
        logged = _num(v) is not None
        if episodes > 0 and key in r and "train/episodes" in r:
            # a log without finished episodes keeps the rolling mean where it was
            n = float(r["train/episodes"] or 0.0) if logged else 0.0
            v = v if n > 0 else 0.0
        elif logged:
            n = 1.0
        else:
            continue
        by.setdefault(r.get("setting", 0), {}).setdefault(r.get("run", 0), []).append((r["env_steps"], v, n))
    out: dict[Any, dict[Any, tuple[np.ndarray, np.ndarray]]] = {}
    for g, runs in by.items():
        for run, pts in runs.items():
            pts.sort()
            xs = np.array([x for x, _, _ in pts])
            vals = np.array([v for _, v, _ in pts], np.float64)
            if episodes > 0:
                n = np.array([c for _, _, c in pts], np.float64)
                cn, cv = np.concatenate([[0.0], np.cumsum(n)]), np.concatenate([[0.0], np.cumsum(n * vals)])
                # lo[i]: the latest start whose logs up to i hold >= E episodes (-1: not yet E)
                lo = np.searchsorted(cn, cn[1:] - episodes, side="right") - 1
                ok = np.nonzero(lo >= 0)[0]
                vals = (cv[ok + 1] - cv[lo[ok]]) / (cn[ok + 1] - cn[lo[ok]])
                xs = xs[ok]
            elif smooth > 1:
                c = np.concatenate([[0.0], np.cumsum(vals)])
                lo = np.maximum(np.arange(len(vals)) + 1 - smooth, 0)
                vals = (c[1:] - c[lo]) / (np.arange(len(vals)) + 1 - lo)
            if len(xs):
                out.setdefault(g, {})[run] = (xs, vals)
    return out


def seed_curves(rows: list[dict[str, Any]], key: str, smooth: int = 1, episodes: int = 0) -> dict[Any, dict[str, np.ndarray]]:
    """``{setting: {x, mean, std, n}}``: metric ``key`` against ``env_steps``, each run (seed)
    smoothed as in :func:`per_seed`, then mean and std over the runs at each x."""
    out = {}
    for g, runs in per_seed(rows, key, smooth, episodes).items():
        at: dict[int, list[float]] = {}
        for xs, vals in runs.values():
            for x, v in zip(xs.tolist(), vals):
                at.setdefault(x, []).append(float(v))
        xs = np.array(sorted(at))
        out[g] = {"x": xs, "mean": np.array([np.mean(at[x]) for x in xs]),
                  "std": np.array([np.std(at[x]) for x in xs]), "n": np.array([len(at[x]) for x in xs])}
    return out


def frames_to(rows: list[dict[str, Any]], key: str, threshold: float, smooth: int = 1,
              episodes: int = 0) -> dict[Any, dict[str, Any]]:
    """``{setting: {runs, reached, frames, final, lowest}}``: per run (seed), the first ``env_steps``
    at which the smoothed metric is >= ``threshold`` (None if never), its last smoothed value, and
    ``lowest``: ``(value, env_steps)`` of its lowest smoothed value from that point on (None if never
    reached), which tells a run that stayed solved from one that collapsed after solving."""
    out = {}
    for g, runs in per_seed(rows, key, smooth, episodes).items():
        frames, final, lowest = {}, {}, {}
        for run, (xs, vals) in sorted(runs.items()):
            hit = np.nonzero(vals >= threshold)[0]
            final[run] = float(vals[-1])
            if len(hit):
                low = hit[0] + int(np.argmin(vals[hit[0]:]))
                frames[run], lowest[run] = int(xs[hit[0]]), (float(vals[low]), int(xs[low]))
            else:
                frames[run], lowest[run] = None, None
        out[g] = {"runs": len(runs), "reached": sum(f is not None for f in frames.values()),
                  "frames": frames, "final": final, "lowest": lowest}
    return out


_BONUS_KEY_HINT = "bonus/KEY names each run's own bonus prefix"  # in every error about an unlogged metric

SIXTHS = (0, 3, 5)  # the first, fourth ("middle") and last sixth of the frames


def _sixth(env_steps: int, frames: int) -> int | None:
    """Index in :data:`SIXTHS` of the sixth of ``frames`` that ``env_steps`` falls in, or None."""
    k = int(6 * (env_steps - 1) // frames)
    return SIXTHS.index(k) if k in SIXTHS else None


def _span(rows: list[dict[str, Any]], frames: int | None, setting: int = 0) -> tuple[list[dict[str, Any]], int]:
    """The rows of sweep setting ``setting`` at or before ``frames`` (all of them where None) and the
    span: ``frames``, or the rows' last ``env_steps``."""
    rows = [r for r in rows if r.get("setting", 0) == setting]
    if frames is not None:
        if frames <= 0:
            raise ValueError(f"frames must be positive, got {frames}")
        rows = [r for r in rows if r["env_steps"] <= frames]
    if not rows:
        raise ValueError("no metrics rows" + (f" at or before {frames:,} frames" if frames is not None else ""))
    return rows, frames or max(r["env_steps"] for r in rows)


def sixth_means(rows: list[dict[str, Any]], keys: Sequence[str], frames: int | None = None,
                setting: int = 0) -> dict[str, list[float | None]]:
    """``{key: [mean in sixth 1, 4, 6]}``: the plain mean over all seeds' logged values of each
    metric (per-update means such as ``ride/reward`` or ``loss/entropy``) in the first, fourth and
    last sixth of the frames (``frames`` and ``setting`` as in :func:`run_summary`); None where nothing
    was logged."""
    rows, frames = _span(rows, frames, setting)
    acc = {k: np.zeros((len(SIXTHS), 2)) for k in keys}
    for r in rows:
        i = _sixth(r["env_steps"], frames)
        for k in keys:
            v = _num(r.get(k))
            if i is not None and v is not None:
                acc[k][i] += (v, 1.0)
    return {k: [float(a / b) if b else None for a, b in acc[k]] for k in keys}


def run_summary(rows: list[dict[str, Any]], windows: int = 8, frames: int | None = None,
                setting: int = 0) -> dict[str, Any]:
    """What a sparse-reward run did, from its metrics rows (all seeds of sweep setting ``setting``
    together): frames
    per seed, goal reaches (``train/success`` x ``train/episodes`` summed) over all training episodes,
    in ``windows`` equal spans of frames and per seed, the mean distinct states per finished episode
    (the bonus's ``*/distinct_states``, weighted by episodes) in the first, fourth ("middle") and
    last sixth of the frames, and each seed's last evaluation success on training and held-out levels.
    ``frames`` fixes the span (rows past it are dropped) so that runs of different lengths are
    counted in the same windows; by default it is the run's own last ``env_steps``."""
    rows, frames = _span(rows, frames, setting)
    seen = max(r["env_steps"] for r in rows)
    seeds = sorted({r.get("run", 0) for r in rows})
    span = frames / windows
    hits = np.zeros(windows)
    per_seed_hits = {s: 0.0 for s in seeds}
    episodes = 0.0
    dkey = next((k for r in rows[:50] for k in r if k.endswith("/distinct_states")), None)
    dist = np.zeros((3, 2))  # sixths 1 / 4 / 6: (sum of episode-weighted values, episodes)
    last_eval: dict[int, list[Any]] = {s: [None, None] for s in seeds}
    for r in sorted(rows, key=lambda r: r["env_steps"]):
        n = _num(r.get("train/episodes")) or 0.0
        episodes += n
        succ = _num(r.get("train/success"))
        if n and succ is not None:
            hits[min(int((r["env_steps"] - 1) // span), windows - 1)] += succ * n
            per_seed_hits[r.get("run", 0)] += succ * n
        d = _num(r.get(dkey)) if dkey else None
        sixth = _sixth(r["env_steps"], frames)
        if d is not None and n and sixth is not None:
            dist[sixth] += (d * n, n)
        for i, k in enumerate(("eval_train/success", "eval_test/success")):
            v = _num(r.get(k))
            if v is not None:
                last_eval[r.get("run", 0)][i] = v
    return {"frames_per_seed": int(seen), "seeds": len(seeds), "successes": int(round(hits.sum())),
            "episodes": int(round(episodes)), "per_window": [int(round(h)) for h in hits],
            "per_seed": [int(round(per_seed_hits[s])) for s in seeds],
            "distinct_states": [float(a / b) if b else None for a, b in dist], "last_eval": list(last_eval.values())}


def stretch_means(rows: list[dict[str, Any]], edges: Sequence[int], keys: Sequence[str],
                  setting: int = 0) -> dict[str, list[float | None]]:
    """Per stretch of frames ``(edges[i], edges[i + 1]]``: the goal reaches (``train/success`` x
    ``train/episodes``, summed over seeds; key ``"goal reaches"``) and the plain mean over all seeds' logged
    values of each of ``keys`` (None where nothing was logged), for sweep setting ``setting``. Stretches of
    the experimenter's choosing, where :func:`sixth_means` splits a run into sixths: to compare runs over the
    same frames whatever their lengths (a run shorter than the last edge has None there)."""
    if len(edges) < 2 or any(b <= a for a, b in zip(edges, edges[1:])) or edges[0] < 0:
        raise ValueError(f"edges must be at least two increasing frame counts >= 0, got {list(edges)}")
    rows = [r for r in rows if r.get("setting", 0) == setting]
    n = len(edges) - 1
    hits, seen = np.zeros(n), np.zeros(n, bool)
    acc = {k: np.zeros((n, 2)) for k in keys}
    for r in rows:
        i = int(np.searchsorted(edges, r["env_steps"], side="left")) - 1  # edges[i] < env_steps <= edges[i + 1]
        if not 0 <= i < n:
            continue
        seen[i] = True
        eps, succ = _num(r.get("train/episodes")) or 0.0, _num(r.get("train/success"))
        if eps and succ is not None:
            hits[i] += succ * eps
        for k in keys:
            v = _num(r.get(k))
            if v is not None:
                acc[k][i] += (v, 1.0)
    out: dict[str, list[float | None]] = {"goal reaches": [float(h) if ok else None for h, ok in zip(hits, seen)]}
    out.update({k: [float(a / b) if b else None for a, b in acc[k]] for k in keys})
    return out


def _frames_label(f: int) -> str:
    """``1.5M``, ``500k``, ``0``: a frame count for a column header."""
    for div, unit in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if f >= div:
            return f"{f / div:.4g}{unit}"
    return str(f)


def stretches_markdown(run_dirs: Sequence[str | Path], edges: Sequence[int], metrics: Sequence[str] = (),
                       labels: Sequence[str] | None = None, per_seed: bool = False) -> str:
    """A markdown table of :func:`stretch_means`: one column per stretch of frames, one row per metric and run
    directory (goal reaches first; one row per setting where a directory holds a sweep). ``per_seed`` splits
    each of those rows into one per run of the directory (``LABEL seed S``), so seeds trained as one program
    can be read side by side. ``bonus/KEY`` names each run's own bonus metric, as in :func:`summary_markdown`;
    a key that no run logged is an error."""
    runs, logged = _run_settings(run_dirs, labels, metrics)
    if per_seed:
        runs = [(f"{lab} seed {_seed_of(part)}", part, g, keys) for lab, rows, g, keys in runs
                for part in _split_runs([r for r in rows if r.get("setting", 0) == g])]
    tables = [(lab, stretch_means(rows, edges, keys, g), keys) for lab, rows, g, keys in runs]
    _check_logged({k: any(v is not None for _, t, ks in tables for v in t[ks[j]]) for j, k in enumerate(metrics)},
                  logged)
    cols = [f"{_frames_label(a)}-{_frames_label(b)}" for a, b in zip(edges, edges[1:])]
    lines = ["| metric | run | " + " | ".join(cols) + " |", "|---|---|" + "---:|" * len(cols)]
    for j, metric in enumerate(["goal reaches", *metrics]):
        fmt = (lambda v: f"{v:,.0f}") if j == 0 else (lambda v: f"{v:.3g}")
        for lab, t, keys in tables:
            vals = t["goal reaches"] if j == 0 else t[keys[j - 1]]
            lines.append(f"| {metric} | {lab} | " + " | ".join("—" if v is None else fmt(v) for v in vals) + " |")
    return "\n".join(lines) + "\n"


def _split_runs(rows: list[dict[str, Any]]) -> list[list[dict[str, Any]]]:
    """``rows`` grouped by their ``run`` index (0 where absent), in the order of the index."""
    groups: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(int(r.get("run", 0)), []).append(r)
    return [groups[k] for k in sorted(groups)]


def _seed_of(rows: list[dict[str, Any]]) -> Any:
    """The seed the rows of one run logged (its ``run`` index where they logged none)."""
    return rows[0].get("seed", rows[0].get("run", 0))


def parse_frames(text: str) -> int:
    """``"1.5M"`` -> 1,500,000: a frame count, plain (``3e7``) or with a k / M / G suffix."""
    t = text.strip()
    mult = {"k": 1e3, "M": 1e6, "G": 1e9}.get(t[-1:], 1.0)
    try:
        v = float(t[:-1] if mult != 1.0 else t) * mult
    except ValueError:
        raise ValueError(f"{text!r} is not a frame count (e.g. 0, 3e7, 500k, 1.5M)") from None
    if v < 0 or v != int(v):
        raise ValueError(f"{text!r} is not a whole, non-negative frame count")
    return int(v)


def _resolve_metrics(keys: Sequence[str], cfg: dict[str, Any], params: dict[str, Any] | None = None) -> list[str]:
    """``keys`` with a leading ``bonus/`` replaced by the bonus name of the run of config ``cfg`` (the prefix
    its intrinsic reward logs under: ``ride/``, ``count/``, ...), so one column serves runs of different
    bonuses; where the program holds several (``ride+icm``), the one the setting (swept ``params``) learns from."""
    if not any(k.startswith("bonus/") for k in keys):
        return list(keys)
    bonus = picked_bonus(cfg.get("bonus", "none"), cfg.get("coefs", {}), params) or "none"
    return [f"{bonus}/{k[len('bonus/'):]}" if k.startswith("bonus/") else k for k in keys]


def _own_metric(fn: Any, rows: list[dict[str, Any]], metric: str, cfg: dict[str, Any],
                settings: dict[int, dict[str, Any]], *args: Any) -> dict[Any, Any]:
    """``{setting: fn(rows, key, *args)[setting]}`` with ``key`` the setting's own name for ``metric`` (a
    leading ``bonus/`` resolved as in :func:`_resolve_metrics`, per setting where a sweep picks the bonus)."""
    keys = {g: _resolve_metrics([metric], cfg, params)[0] for g, params in settings.items()}
    out: dict[Any, Any] = {}
    for key in dict.fromkeys(keys.values()):
        out.update({g: v for g, v in fn(rows, key, *args).items() if keys.get(int(g)) == key})
    return dict(sorted(out.items()))


def _short(values: np.ndarray) -> list:
    """``values`` as a list with floats to 6 significant digits: the curves are means of float32 metrics, and the
    digits beyond made ``curves.json`` files 3x larger (results folders travel to the GPU machine, 64 MiB at most)."""
    if not np.issubdtype(np.asarray(values).dtype, np.floating):
        return np.asarray(values).tolist()
    return [float(f"{v:.6g}") for v in np.asarray(values).tolist()]


def _settings(rows: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    """``{setting: its swept values}`` of a directory's rows, in setting order (``{0: {}}`` for a plain run)."""
    out: dict[int, dict[str, Any]] = {}
    for r in rows:
        out.setdefault(int(r.get("setting", 0)), r.get("params") or {})
    return dict(sorted(out.items()))


def _params_label(label: str, params: dict[str, Any], bonus: str = "none") -> str:
    """``label [lr=0.0003, ent_coef=0.01]``: a sweep setting named by its swept values (a swept
    ``coefs.bonus_pick`` of a several-bonus program by the bonus it picks)."""
    from jaxrl_gen.report import params_label

    return f"{label} [{params_label(params, bonus)}]"


def _setting_label(series: dict[str, Any], g: Any) -> str:
    """The label of setting ``g`` of one curves series: its swept values, or its index where none were logged."""
    params = series.get("settings", {}).get(g)
    return _params_label(series["label"], params, series.get("bonus", "none")) if params else f"{series['label']} [setting {g}]"


def _run_settings(run_dirs: Sequence[str | Path], labels: Sequence[str] | None,
                  metrics: Sequence[str]) -> tuple[list[tuple[str, list[dict[str, Any]], int, list[str]]], set[str]]:
    """``(label, rows, setting, metrics resolved to its own bonus)`` per setting of each run directory (a sweep's
    folder standing for its parts; a directory's settings labelled by their swept values where it holds several),
    and every key the directories logged, for :func:`_check_logged`."""
    dirs = _expand_sweeps(run_dirs)
    if labels is not None and len(labels) != len(dirs):
        raise ValueError(f"{len(labels)} labels for {len(dirs)} run directories")
    out, logged = [], set()
    for i, (d, name) in enumerate(dirs):
        rows = _metrics(d)
        logged |= {k for r in rows[:50] for k in r}
        settings = _settings(rows)
        base = labels[i] if labels else name
        # the run's config, read once and only where a column (bonus/KEY) or a label (a swept pick) needs it
        needs_cfg = any(k.startswith("bonus/") for k in metrics) or any("coefs.bonus_pick" in p for p in settings.values())
        cfg = run_config(d) if needs_cfg else {}
        bonus = cfg.get("bonus", "none")
        for g, params in settings.items():
            lab = _params_label(base, params, bonus) if len(settings) > 1 else base
            out.append((lab, rows, g, _resolve_metrics(metrics, cfg, params)))
    return out, logged


def _check_logged(found: dict[str, bool], logged: set[str]) -> None:
    """Refuse the keys of ``found`` that no run logged (False), listing the keys the runs did log."""
    missing = [k for k, ok in found.items() if not ok]
    if missing:
        raise ValueError(f"no run logged {', '.join(missing)}; logged keys: {', '.join(sorted(logged))} "
                         f"({_BONUS_KEY_HINT})")


def summary_markdown(run_dirs: Sequence[str | Path], labels: Sequence[str] | None = None, windows: int = 8,
                     frames: int | None = None, metrics: Sequence[str] = ()) -> str:
    """A markdown table of :func:`run_summary` per run directory (``frames``: a common span; one row
    per setting, labelled with its swept values, where a directory holds a sweep), with
    one more column per key of ``metrics``: its :func:`sixth_means` (``bonus/...`` names the run's
    own bonus metric; a key that no run logged is an error that lists the logged keys)."""
    runs, logged = _run_settings(run_dirs, labels, metrics)
    head = "".join(f" {k}, sixths 1 / 4 / 6 |" for k in metrics)
    lines = ["| run | frames per seed | successes / training episodes (all seeds) | successes per "
             f"1/{windows} of the frames | per seed | distinct states per episode, sixths 1 / 4 / 6 "
             "(episode-weighted) | last eval success, train / held-out levels (per seed) |" + head,
             "|---|---:|---|---|---|---|---|" + "---|" * len(metrics)]
    found = {k: False for k in metrics}
    for lab, rows, g, keys in runs:
        s = run_summary(rows, windows, frames, g)
        dist = " / ".join("—" if v is None else f"{v:.0f}" for v in s["distinct_states"])
        ev = ", ".join("/".join("—" if v is None else f"{v:.2f}" for v in e) for e in s["last_eval"])
        means = sixth_means(rows, keys, frames, g)
        extra = ""
        for k, rk in zip(metrics, keys):
            found[k] |= any(v is not None for v in means[rk])
            extra += " " + " / ".join("—" if v is None else f"{v:.3g}" for v in means[rk]) + " |"
        lines.append(f"| {lab} | {s['frames_per_seed'] / 1e6:.2f}M | {s['successes']:,} / {s['episodes']:,} | "
                     f"{', '.join(map(str, s['per_window']))} | {', '.join(map(str, s['per_seed']))} | {dist} | "
                     f"{ev} |" + extra)
    _check_logged(found, logged)
    return "\n".join(lines) + "\n"


def _smoothing(smooth: int, episodes: int) -> str:
    if episodes > 0:
        return f"each seed's rolling mean over its last {episodes} episodes"
    return f"each seed smoothed over {smooth} logs"


def frames_to_markdown(series: list[dict[str, Any]], metric: str, threshold: float, smooth: int,
                       episodes: int = 0) -> str:
    """A table of :func:`frames_to` per run directory (and setting)."""
    lines = [f"Frames per run until `{metric}` ({_smoothing(smooth, episodes)}) first reaches "
             f"{threshold:g}; mean over the seeds that reached it. Lowest after: each seed's lowest value from "
             "then on (at frames).", "",
             "| run | env | seeds reached | frames to threshold (mean) | per seed | final value (mean ± std) "
             "| lowest after, per seed |",
             "|---|---|---|---:|---|---|---|"]
    for s in series:
        for g, t in s["frames_to"].items():
            hit = [f for f in t["frames"].values() if f is not None]
            mean = f"{np.mean(hit):,.0f}" if hit else "never"
            per = ", ".join("—" if f is None else f"{f:,}" for f in t["frames"].values())
            fin = np.array(list(t["final"].values()))
            lab = s["label"] if len(s["frames_to"]) == 1 else _setting_label(s, g)
            low = ", ".join("—" if v is None else f"{v[0]:.2f} ({v[1] / 1e6:.2f}M)" for v in t["lowest"].values())
            lines.append(f"| {lab} | {s['env']} | {t['reached']}/{t['runs']} | {mean} | {per} | "
                         f"{fin.mean():.3f} ± {fin.std():.3f} | {low} |")
    return "\n".join(lines) + "\n"


def learning_curves(run_dirs: Sequence[str | Path], out: str | Path, metric: str = "train/success",
                    labels: Sequence[str] | None = None, smooth: int = 1,
                    threshold: float | None = None, episodes: int = 0) -> dict[str, Any]:
    """Plot ``metric`` (and ``<bonus>/distinct_states`` where logged) of several run directories;
    see the module docstring. With ``threshold``, also write ``frames_to.md``: frames per seed until
    the metric first reaches it. Returns ``{"path", "json", "series"}`` (and ``"table"``)."""
    run_dirs = [d for d, _ in _expand_sweeps(run_dirs)]
    if labels is not None and len(labels) != len(run_dirs):
        raise ValueError(f"--labels: {len(labels)} labels for {len(run_dirs)} run directories")
    series = []
    for i, d in enumerate(run_dirs):
        d = Path(d)
        c = run_config(d)
        rows = _metrics(d)
        bonus, algo = c.get("bonus", "none"), c.get("algo", "?")
        base = labels[i] if labels else f"{bonus} ({algo})"
        settings = _settings(rows)
        panels = {"metric": _own_metric(seed_curves, rows, metric, c, settings, smooth, episodes)}
        if threshold is not None:
            panels["frames_to"] = _own_metric(frames_to, rows, metric, c, settings, threshold, smooth, episodes)
        if bonus != "none":  # every module of a program counts the same states; the first one's metric
            panels["distinct"] = seed_curves(rows, f"{bonus_parts(bonus)[0]}/distinct_states", smooth, episodes)
        series.append({"dir": str(d), "label": base, "bonus": bonus, "algo": algo, "env": c.get("env"),
                       "settings": settings, **panels})
    seen_labels = [s["label"] for s in series]
    for s in series:  # the same method twice: tell the directories apart
        if seen_labels.count(s["label"]) > 1 and not labels:
            s["label"] = f"{s['label']} {Path(s['dir']).name}"
    if not any(s["metric"] for s in series):
        hint = f" ({_BONUS_KEY_HINT})" if metric.startswith("bonus/") else ""
        raise ValueError(f"metric {metric!r} is in none of the runs' metrics.jsonl{hint}")
    has_distinct = any(s.get("distinct") for s in series)
    plt = pyplot()
    n_pan = 2 if has_distinct else 1
    fig, axes = plt.subplots(1, n_pan, figsize=(5.6 * n_pan, 4.0), squeeze=False)
    colours: dict[tuple[int, Any], str] = {}  # one colour per (directory, setting), the same in both panels
    for s_i, s in enumerate(series):
        for ax, key, name in zip(axes[0], ("metric", "distinct"), (metric, "distinct states per episode")):
            for g, cur in (s.get(key) or {}).items():
                if len(cur["x"]) == 0:
                    continue
                colour = colours.setdefault((s_i, g), f"C{len(colours) % 10}")
                lab = s["label"] if len(s[key]) == 1 else _setting_label(s, g)
                marker = "o" if len(cur["x"]) < 30 else None
                ax.plot(cur["x"], cur["mean"], color=colour, label=lab, marker=marker, ms=3)
                ax.fill_between(cur["x"], cur["mean"] - cur["std"], cur["mean"] + cur["std"], color=colour, alpha=0.2)
    envs = sorted({str(s["env"]) for s in series})
    seeds = sorted({int(cur["n"].max()) for s in series for cur in s["metric"].values() if len(cur["n"])})
    for ax, name, title in zip(axes[0], (metric, "distinct states per episode"), (metric, "<bonus>/distinct_states")):
        ax.set_xlabel("environment frames per run")
        ax.set_ylabel(name)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{', '.join(envs)}: mean ± std over seeds (n = {'/'.join(map(str, seeds))})"
                 + (f", {_smoothing(smooth, episodes)}" if smooth > 1 or episodes > 0 else ""), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    tolist = lambda panel: {str(g): {k: _short(v) for k, v in cur.items()} for g, cur in (panel or {}).items()}
    data = [{**{k: s[k] for k in ("dir", "label", "bonus", "algo", "env")}, "metric": tolist(s["metric"]),
             "distinct_states": tolist(s.get("distinct"))} for s in series]
    if threshold is not None:
        for d, s in zip(data, series):
            d["frames_to"] = {str(g): t for g, t in s["frames_to"].items()}
    (out / "curves.json").write_text(json.dumps({"metric": metric, "smooth": smooth, "episodes": episodes,
                                                 "threshold": threshold,
                                                 "runs": data}, separators=(",", ":")))
    res = {"path": str(path), "json": str(out / "curves.json"), "series": series}
    if threshold is not None:
        res["table"] = str(out / "frames_to.md")
        (out / "frames_to.md").write_text(frames_to_markdown(series, metric, threshold, smooth, episodes))
    return res


def _parser(command: str, description: str, label_default: str = "its name") -> argparse.ArgumentParser:
    """The parser of one metrics command: its run directories and their labels, the rest added by the caller."""
    p = argparse.ArgumentParser(prog=f"python -m jaxrl_gen.analysis.exploration {command}", description=description)
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--labels", nargs="+", help=f"one label per run directory (default: {label_default})")
    return p


def _curves_parser() -> argparse.ArgumentParser:
    p = _parser("curves", "Learning curves (mean ± std over seeds) of several run directories.", "bonus (algo)")
    p.add_argument("--out", default=".", help="output directory for curves.png / curves.json")
    p.add_argument("--metric", default="train/success",
                   help="the metric to plot (bonus/KEY: each run's own bonus's, e.g. bonus/impact is ride/impact)")
    p.add_argument("--smooth", type=int, default=1, help="moving average over the last K logged values per seed")
    p.add_argument("--episodes", type=int, default=0,
                   help="instead of --smooth: rolling mean over each seed's last E finished episodes (the "
                        "thesis uses 100), weighting each log by its train/episodes; earlier points are dropped")
    p.add_argument("--threshold", type=float, help="also write frames_to.md: frames until the metric reaches this")
    return p


def _summary_parser() -> argparse.ArgumentParser:
    p = _parser("summary", "A markdown table of goal reaches, distinct states and evaluations per run directory.")
    p.add_argument("--windows", type=int, default=8, help="equal spans of frames to count successes in")
    p.add_argument("--frames", type=int, help="count every run over its first FRAMES frames per seed (the same "
                                              "windows for runs of different lengths; default: each run's own)")
    p.add_argument("--metrics", nargs="+", default=[], metavar="KEY",
                   help="also the mean of each metric in sixths 1, 4 and 6 of the frames (e.g. loss/entropy, "
                        "bonus_norm/return_std; bonus/reward_left is the run's own bonus's reward_left)")
    return p


def _stretches_parser() -> argparse.ArgumentParser:
    p = _parser("stretches", "A markdown table of goal reaches and metric means per stretch of frames, for several "
                             "run directories.")
    p.add_argument("--edges", nargs="+", required=True, metavar="FRAMES",
                   help="increasing frame counts per seed that bound the stretches (e.g. 0 1M 3M 8M 2e7)")
    p.add_argument("--metrics", nargs="+", default=[], metavar="KEY",
                   help="metrics to average per stretch (e.g. loss/entropy bonus/impact bonus/distinct_states)")
    p.add_argument("--per-seed", action="store_true",
                   help="one row per run (seed) of each directory instead of its seeds pooled")
    return p


METRICS_COMMANDS = {"curves": _curves_parser, "summary": _summary_parser, "stretches": _stretches_parser}


def metrics_main(argv: Sequence[str]) -> int:
    """The commands that read only ``metrics.jsonl`` (``argv[0]``: a key of :data:`METRICS_COMMANDS`), for
    ``python -m jaxrl_gen.analysis.exploration``; 2 and a message on bad input."""
    name, rest = argv[0], list(argv[1:])
    try:
        a = METRICS_COMMANDS[name]().parse_args(rest)
        if name == "summary":
            print(summary_markdown(a.run_dirs, a.labels, max(1, a.windows), a.frames, a.metrics), end="")
        elif name == "stretches":
            print(stretches_markdown(a.run_dirs, [parse_frames(e) for e in a.edges], a.metrics, a.labels,
                                     a.per_seed), end="")
        else:
            res = learning_curves(a.run_dirs, a.out, a.metric, a.labels, max(1, a.smooth), a.threshold,
                                  max(0, a.episodes))
            print(f"wrote {res['path']} and {res['json']}" + (f" and {res['table']}" if "table" in res else ""))
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0
