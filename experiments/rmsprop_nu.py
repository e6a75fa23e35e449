"""How RMSProp's second-moment estimate compares with its epsilon in a run's checkpoint.

    python experiments/rmsprop_nu.py RUN_DIR [--eps 1e-5]

RMSProp steps each parameter by ``lr * g / (sqrt(nu) + eps)``. Where ``sqrt(nu)`` (the running RMS of
that parameter's gradient) is far below ``eps`` the step shrinks to ``lr * g / eps``, far below the
intended ``~lr``. Prints, per run in the directory, the share of the policy optimiser's parameters with
``sqrt(nu)`` below ``eps`` and below ``eps / 100``, and the median and 90th percentile of ``sqrt(nu)``.
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

from jaxrl_gen.analysis.exploration import load_runs


def nu_table(run_dir: str, eps: float) -> str:
    _, state, runs, info = load_runs(run_dir)
    nus = [x for path, x in jax.tree_util.tree_leaves_with_path(state.opt_state)
           if any(getattr(k, "name", None) == "nu" for k in path)]  # the field ``nu`` of optax's RMSProp state
    if not nus:
        raise SystemExit(f"{run_dir}: the checkpoint's optimiser state has no RMSProp nu (optimizer = adam?)")
    lines = [f"checkpoint after update {info['checkpoint'].get('update')} of {run_dir}", "",
             f"| run | swept values | parameters | sqrt(nu) < {eps:g} | sqrt(nu) < {eps / 100:g} | median sqrt(nu) "
             "| 90th pct |", "|---|---|---:|---:|---:|---:|---:|"]
    for r, run in enumerate(runs):
        a = np.sqrt(np.concatenate([np.asarray(x[r]).ravel() for x in nus]))
        lines.append(f"| {r} | {run.get('params') or ''} | {a.size:,} | {(a < eps).mean():.3f} | "
                     f"{(a < eps / 100).mean():.3f} | {np.median(a):.2e} | {np.percentile(a, 90):.2e} |")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run_dir")
    p.add_argument("--eps", type=float, default=1e-5, help="the optimiser's epsilon (the presets' opt_eps)")
    a = p.parse_args()
    print(nu_table(a.run_dir, a.eps))


if __name__ == "__main__":
    main()
