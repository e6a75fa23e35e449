"""``python -m jaxrl_gen.bench``: throughput tables, compile time apart.

* ``env``: environment steps/s with random actions in one jitted ``lax.scan``, auto-reset on;
* ``train``: full-training env-steps/s (rollout + PPO update + evaluation) for the default task;
* ``sweep``: many runs (settings x seeds) in one program vs one run;
* ``split``: PPO training vs its environment alone (where the time goes);
* ``explore``: a config file's training (e.g. ``experiments/ride/MultiRoom-N12-S10.toml``) with its
  exploration bonus, without it, and its environment alone, at several env counts;
* ``minigrid`` / ``pixel``: the gridworld and pixel-game benchmarks of those families (with peers).

Prints the device and package versions first; ``--json FILE`` also writes the rows.
"""

from __future__ import annotations

import argparse
import importlib
import json
import platform
import sys
import time
from typing import Any

import jax
import jax.numpy as jnp

SUITES = ("env", "train", "sweep", "split", "explore", "lstm", "minigrid", "pixel")


def versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for pkg in ("jax", "jaxlib", "flax", "optax", "chex", "numpy"):
        try:
            out[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def device_name() -> str:
    d = jax.devices()[0]
    return f"{d.platform}:{d.device_kind} x{jax.device_count()}"


def _timed(fn, *args, repeats: int = 3) -> tuple[float, float]:
    """(compile seconds, best run seconds) of a jitted ``fn``."""
    t0 = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(*args))
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best


def env_rollout(name: str, num_envs: int, num_steps: int, reset_ratio: int = 1, level_pool: int = 0,
                rollout_len: int | None = None):
    """A ``key -> checksum`` function stepping ``num_envs`` envs of ``name`` ``num_steps`` times
    with random actions; with ``level_pool``, a new pool every ``rollout_len`` steps, as in training."""
    from jaxrl_gen.envs.registry import get_preset, make
    from jaxrl_gen.envs.wrappers import vec_env

    env, params = make(name)
    venv = vec_env(env, num_envs, get_preset(name).train_levels(), reset_ratio, level_pool)
    space = env.action_space(params)
    chunk = rollout_len or num_steps
    if num_steps % chunk:
        raise ValueError(f"num_steps ({num_steps}) must be a multiple of rollout_len ({chunk})")

    def rollout(key):
        k0, k1 = jax.random.split(key)
        _, state = venv.reset(k0, params)

        def body(c, k):
            state, acc, pool = c
            ka, ks = jax.random.split(k)
            act = jax.vmap(space.sample)(jax.random.split(ka, num_envs))
            (obs, state, r, term, trunc, _), pool = venv.step_pool(ks, state, act, params, pool)
            return (state, acc + r.sum() + obs.astype(jnp.float32).mean(), pool), None

        def segment(c, k):
            state, acc = c
            k_pool, k_steps = jax.random.split(k)
            pool = venv.new_pool(k_pool, params)
            (state, acc, _), _ = jax.lax.scan(body, (state, acc, pool), jax.random.split(k_steps, chunk))
            return (state, acc), None

        (_, acc), _ = jax.lax.scan(segment, (state, jnp.zeros(())), jax.random.split(k1, num_steps // chunk))
        return acc

    return rollout


def bench_env(envs: list[str], batch_sizes: list[int], num_steps: int) -> list[dict[str, Any]]:
    rows = []
    for name in envs:
        for n in batch_sizes:
            compile_s, run_s = _timed(env_rollout(name, n, num_steps), jax.random.PRNGKey(0))
            rows.append({"suite": "env", "task": name, "num_envs": n, "steps_per_s": n * num_steps / run_s,
                         "compile_s": compile_s})
            print(_fmt(rows[-1]), flush=True)
    return rows


def bench_train(env: str, batch_sizes: list[int], num_seeds: int, updates: int) -> list[dict[str, Any]]:
    """Full-training throughput: ``updates`` PPO updates per compiled chunk."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
    from jaxrl_gen.algos.registry import config_for

    rows = []
    for n in batch_sizes:
        cfg = config_for("ppo", {"env": env, "num_envs": n, "num_steps": 32, "num_seeds": num_seeds,
                                 "log_every": updates, "total_steps": n * 32 * updates, "num_eval_envs": 16})
        tr = Trainer(cfg)
        hp = batch_hparams(cfg)
        state = tr.init(run_keys(cfg), hp)
        compile_s, run_s = _timed(tr._chunk, state, hp, jnp.int32(0), repeats=2)
        steps = n * 32 * updates * num_seeds
        rows.append({"suite": "train", "task": f"{env} ppo x{num_seeds} seeds", "num_envs": n,
                     "steps_per_s": steps / run_s, "compile_s": compile_s})
        print(_fmt(rows[-1]), flush=True)
    return rows


def bench_sweep(env: str, runs_list: list[int], num_envs: int, updates: int, extra: dict | None = None,
                split: bool = False) -> list[dict[str, Any]]:
    """Sweep scaling: ``R`` PPO runs (settings x seeds, distinct learning rates) in one program;
    env-steps/s summed over runs, and compile time. With ``split``, also the environment alone over
    the same ``R * num_envs`` envs and steps (random actions, same reset mode): its share of the time."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
    from jaxrl_gen.algos.registry import config_for

    rows, base = [], None
    for n_runs in runs_list:
        cfg = config_for("ppo", {"env": env, "num_envs": num_envs, "num_steps": 32, "num_seeds": n_runs,
                                 "log_every": updates, "total_steps": num_envs * 32 * updates, "num_eval_envs": 16,
                                 **(extra or {})})
        tr = Trainer(cfg)
        hp = batch_hparams(cfg)
        hp = hp.replace(lr=jnp.geomspace(1e-4, 1e-2, n_runs).astype(jnp.float32))
        state = tr.init(run_keys(cfg), hp)
        compile_s, run_s = _timed(tr._chunk, state, hp, jnp.int32(0), repeats=2)
        sps = num_envs * 32 * updates * n_runs / run_s
        base = base or sps / n_runs
        rows.append({"suite": "sweep", "task": f"{env} ppo, {n_runs} runs (x{sps / base:.1f} of 1 run)",
                     "num_envs": num_envs, "runs": n_runs, "steps_per_s": sps, "compile_s": compile_s})
        print(_fmt(rows[-1]), flush=True)
        if split:
            c_env, t_env = _timed(env_rollout(env, n_runs * num_envs, 32 * updates, cfg.reset_ratio, cfg.level_pool, 32),
                                  jax.random.PRNGKey(0), repeats=2)
            rows.append({"suite": "sweep", "task": f"{env} env alone, {n_runs} runs' envs ({100 * t_env / run_s:.0f}% of training)",
                         "num_envs": n_runs * num_envs, "runs": n_runs, "steps_per_s": n_runs * num_envs * 32 * updates / t_env,
                         "compile_s": c_env})
            print(_fmt(rows[-1]), flush=True)
    return rows


def bench_split(env: str, num_envs: int, updates: int, torso: str, reset_ratio: int) -> list[dict[str, Any]]:
    """Where PPO's time goes: the full training chunk vs the environment alone (same envs, same
    steps, random actions); the remainder is the network (acting, update) and the optimiser."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
    from jaxrl_gen.algos.registry import config_for

    steps = 256
    cfg = config_for("ppo", {"env": env, "num_envs": num_envs, "num_steps": steps, "log_every": updates,
                             "total_steps": num_envs * steps * updates, "num_eval_envs": 16, "eval_steps": 16,
                             "torso": torso, "hidden": [256], "num_epochs": 3, "num_minibatches": 8,
                             "reset_ratio": reset_ratio})
    tr = Trainer(cfg)
    hp = batch_hparams(cfg)
    state = tr.init(run_keys(cfg), hp)
    c_train, t_train = _timed(tr._chunk, state, hp, jnp.int32(0), repeats=2)
    c_env, t_env = _timed(env_rollout(env, num_envs, steps * updates, reset_ratio), jax.random.PRNGKey(0), repeats=2)
    total = num_envs * steps * updates
    rows = [{"suite": "split", "task": f"{env} PPO ({torso}) full training", "num_envs": num_envs,
             "steps_per_s": total / t_train, "compile_s": c_train},
            {"suite": "split", "task": f"{env} env alone ({100 * t_env / t_train:.0f}% of training time)",
             "num_envs": num_envs, "steps_per_s": total / t_env, "compile_s": c_env}]
    for r in rows:
        print(_fmt(r), flush=True)
    return rows


def bench_explore(path: str, batch_sizes: list[int], updates: int, num_seeds: int) -> list[dict[str, Any]]:
    """Frames/s of a config file's training chunk (``updates`` updates, ``num_seeds`` runs) with
    its bonus, with ``bonus = "none"``, and of its environment alone with random actions."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
    from jaxrl_gen.algos.registry import config_for
    from jaxrl_gen.config import load_file

    opts = load_file(path)
    opts.pop("sweep", None)  # a [sweep] table's settings vary traced values only here; the base config is timed
    rows = []
    for n in batch_sizes:
        base = {**opts, "num_envs": n, "num_seeds": num_seeds, "log_every": updates,
                "total_steps": n * opts.get("num_steps", 32) * updates * 2, "num_eval_envs": 8, "eval_steps": 8}
        for bonus in dict.fromkeys([opts.get("bonus", "none"), "none"]):
            run_opts = {**base, "bonus": bonus}
            if bonus == "none":  # no bonus to pick from
                run_opts["coefs"] = {k: v for k, v in base.get("coefs", {}).items() if k != "bonus_pick"}
            cfg = config_for(opts.get("algo", "ppo"), run_opts)
            tr = Trainer(cfg)
            hp = batch_hparams(cfg)
            state = tr.init(run_keys(cfg), hp)
            c, t = _timed(tr._chunk, state, hp, jnp.int32(0), repeats=2)
            frames = cfg.batch_size * updates * num_seeds
            rows.append({"suite": "explore", "task": f"{cfg.env} {cfg.algo}+{bonus} x{num_seeds}", "num_envs": n,
                         "steps_per_s": frames / t, "compile_s": c, "seconds_per_update": t / updates})
            print(_fmt(rows[-1]), flush=True)
            if bonus != "none":  # where the time goes: the rollouts alone (acting, the bonus's per-step counts)
                c, t = _timed(_acting(tr, hp, updates), state, repeats=2)
                rows.append({"suite": "explore", "task": f"{cfg.env} {cfg.algo}+{bonus} acting only", "num_envs": n,
                             "steps_per_s": frames / t, "compile_s": c, "seconds_per_update": t / updates})
                print(_fmt(rows[-1]), flush=True)
        steps = cfg.num_steps * updates
        c, t = _timed(env_rollout(cfg.env, n * num_seeds, steps, cfg.reset_ratio, cfg.level_pool, cfg.num_steps),
                      jax.random.PRNGKey(0), repeats=2)
        rows.append({"suite": "explore", "task": f"{cfg.env} env alone", "num_envs": n * num_seeds,
                     "steps_per_s": n * num_seeds * steps / t, "compile_s": c})
        print(_fmt(rows[-1]), flush=True)
    return rows


def _acting(trainer: Any, hp: Any, updates: int):
    """``updates`` rollouts of every run with the policy held fixed: the acting share of a training chunk. Every
    field of each rollout is reduced into the output, so none of its computation is left out."""

    def acting(state):
        def body(s, _):
            s, traj = jax.vmap(trainer._rollout)(s, hp)
            return s, sum(jnp.sum(x.astype(jnp.float32)) for x in jax.tree_util.tree_leaves(traj))

        return jax.lax.scan(body, state, None, length=updates)

    return acting


def bench_lstm(batch_sizes: list[int], size: int, layers: int, steps: int) -> list[dict[str, Any]]:
    """Time of the loss gradient through the learner's recurrent core alone (``layers`` LSTM layers of ``size``,
    ``steps`` x ``n`` inputs of width ``size``, resets at 1%), three ways: the one-step cell scanned over time (the
    learner before the thirty-first session), the unroll with autodiff of its scan, and the unroll with its own
    backward pass (the default). Rows count input steps (``steps * n``) per second."""
    from jaxrl_gen.networks import Recurrent, zero_carry

    rows = []
    for n in batch_sizes:
        ks = jax.random.split(jax.random.PRNGKey(0), 3)
        x = jax.random.normal(ks[0], (steps, n, size))
        reset = jax.random.uniform(ks[1], (steps, n)) < 0.01
        carry = zero_carry("lstm", n, size, layers)
        params = Recurrent("lstm", size, layers).init(ks[2], carry, x, reset, sequence=True)
        for name, own, sequence in (("cell scanned", True, False), ("unroll, autodiff", False, True),
                                    ("unroll, own backward", True, True)):
            core = Recurrent("lstm", size, layers, own_backward=own)

            def loss(p, core=core, sequence=sequence):
                if sequence:
                    return (core.apply(p, carry, x, reset, sequence=True)[1] ** 2).sum()
                hs = jax.lax.scan(lambda c, xr: core.apply(p, c, *xr), carry, (x, reset))[1]
                return (hs ** 2).sum()

            c, t = _timed(jax.grad(loss), params)
            rows.append({"suite": "lstm", "task": f"LSTM {layers}x{size} {name}", "num_envs": n,
                         "steps_per_s": steps * n / t, "compile_s": c, "seconds_per_call": t})
            print(_fmt(rows[-1]), flush=True)
    return rows


TASK_W = 60  # wide enough for the explore suite's longest rows (multi-bonus acting-only)


def _fmt(r: dict[str, Any]) -> str:
    lib = r.get("library", "jaxrl_gen")
    return (f"| {r['suite']:<8} | {r['task']:<{TASK_W}} | {lib:<10} | {r['num_envs']:>6} | "
            f"{r['steps_per_s']:>14,.0f} | {r.get('compile_s', float('nan')):>9.2f} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m jaxrl_gen.bench", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--suites", nargs="+", default=["env", "train"], choices=SUITES)
    p.add_argument("--envs", nargs="+", default=["GridNav-5x5", "PointMass-v0"])
    p.add_argument("--batch-sizes", nargs="+", type=int, default=[1, 64, 1024, 4096])
    p.add_argument("--num-steps", type=int, default=500, help="steps per timed env rollout")
    p.add_argument("--train-batch-sizes", nargs="+", type=int, default=[16, 64, 256])
    p.add_argument("--train-updates", type=int, default=5)
    p.add_argument("--num-seeds", type=int, default=1)
    p.add_argument("--sweep-runs", nargs="+", type=int, default=[1, 8, 32, 128, 512])
    p.add_argument("--sweep-envs", nargs="+", default=["GridNav-5x5"], help="tasks of the sweep suite")
    p.add_argument("--sweep-num-envs", type=int, default=64, help="envs per run in the sweep suite")
    p.add_argument("--sweep-split", action="store_true", help="sweep rows: also time the environment alone")
    p.add_argument("--sweep-level-pool", type=int, default=0,
                   help="gridworld sweep rows: levels per env per rollout from a pool (0: optimistic reset, ratio 16)")
    p.add_argument("--split-env", default="maze")
    p.add_argument("--split-num-envs", type=int, default=64)
    p.add_argument("--split-torso", default="impala")
    p.add_argument("--split-reset-ratio", type=int, default=1)
    p.add_argument("--explore-configs", nargs="+", default=["experiments/ride/MultiRoom-N12-S10.toml"])
    p.add_argument("--explore-num-envs", nargs="+", type=int, default=[32, 256])
    p.add_argument("--lstm-size", type=int, default=1024, help="lstm suite: the core's width (its inputs too)")
    p.add_argument("--lstm-layers", type=int, default=2)
    p.add_argument("--lstm-steps", type=int, default=100, help="lstm suite: unroll length (the learner's T)")
    p.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    a = p.parse_args(argv)
    if any(n < 1 for n in a.batch_sizes + a.train_batch_sizes + a.sweep_runs) or a.num_steps < 1:
        print("error: sizes must be >= 1", file=sys.stderr)
        return 2
    print(f"device: {device_name()} | " + ", ".join(f"{k} {v}" for k, v in versions().items()))
    print(f"| suite    | {'task':<{TASK_W}} | library    | envs   |    env-steps/s | compile s |")
    print(f"|----------|{'-' * (TASK_W + 2)}|------------|--------|----------------|-----------|")
    rows: list[dict[str, Any]] = []

    def save() -> None:
        """Rewrite the JSON after every suite and row, so a run cut short keeps what it measured."""
        if a.json:
            with open(a.json, "w") as f:
                json.dump({"device": device_name(), "versions": versions(), "rows": rows}, f, indent=2)

    if "env" in a.suites:
        rows += bench_env(a.envs, a.batch_sizes, a.num_steps)
        save()
    if "train" in a.suites:
        rows += bench_train("GridNav-5x5", a.train_batch_sizes, a.num_seeds, a.train_updates)
        save()
    if "sweep" in a.suites:
        for env in a.sweep_envs:
            # gridworld levels are costly to generate: optimistic reset or a level pool, as a training run would use
            resets = {"level_pool": a.sweep_level_pool} if a.sweep_level_pool else {"reset_ratio": 16}
            extra = {} if env.startswith(("GridNav", "PointMass")) else {"torso": "minigrid", "hidden": [64], **resets}
            rows += bench_sweep(env, a.sweep_runs, a.sweep_num_envs, a.train_updates, extra, a.sweep_split)
            save()
    if "split" in a.suites:
        rows += bench_split(a.split_env, a.split_num_envs, a.train_updates, a.split_torso, a.split_reset_ratio)
        save()
    if "explore" in a.suites:
        for path in a.explore_configs:
            rows += bench_explore(path, a.explore_num_envs, a.train_updates, a.num_seeds)
            save()
    if "lstm" in a.suites:
        rows += bench_lstm(a.explore_num_envs, a.lstm_size, a.lstm_layers, a.lstm_steps)
        save()
    for suite in ("minigrid", "pixel"):
        if suite in a.suites:
            mod = importlib.import_module(f"jaxrl_gen.benchmarks.{suite}")
            for r in mod.run(a.batch_sizes, a.num_steps):
                r = {"suite": suite, **r}
                rows.append(r)
                print(_fmt(r), flush=True)
                save()
    save()
    return 0


if __name__ == "__main__":
    sys.exit(main())
