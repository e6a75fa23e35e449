"""Rendered-step throughput of the Procgen-style pixel games.

Every step renders a 64x64x3 uint8 observation for every env, with random actions and auto-reset
onto the preset's training levels (``AutoReset`` regenerates a level for every env on every step
and keeps it where an episode ended, so generation is part of the cost). The whole rollout is one
jitted ``lax.scan``; observations are summed so that rendering cannot be optimised away.

    python -m jaxrl_gen.benchmarks.pixel --batch-sizes 64 1024 --num-steps 50
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Iterator

import jax
import jax.numpy as jnp

from jaxrl_gen.envs import registry
from jaxrl_gen.envs.wrappers import AutoReset, OptimisticVecEnv, VecEnv

TASKS = ("maze", "heist", "longmaze")
RESETS = ("auto", "optimistic")
#: what ``run`` measures by default: every game with auto-reset, and Maze with optimistic reset too
DEFAULT = (("maze", "auto"), ("maze", "optimistic"), ("heist", "auto"), ("longmaze", "auto"))


def make_rollout(task: str, num_envs: int, num_steps: int, reset: str = "auto"):
    """A jitted ``key -> checksum`` running ``num_steps`` steps of ``num_envs`` envs of ``task``."""
    env, params = registry.make(task)
    levels = registry.get_preset(task).train_levels()
    if reset == "auto":
        venv = VecEnv(AutoReset(env, levels), num_envs)
    elif reset == "optimistic":
        venv = OptimisticVecEnv(env, num_envs, levels)
    else:
        raise registry.unknown("reset mode", reset, list(RESETS))
    n_actions = env.action_space(params).n

    def rollout(key: jax.Array) -> jax.Array:
        k_reset, k_run = jax.random.split(key)
        _, state = venv.reset(k_reset, params)

        def body(carry, _):
            state, key, acc = carry
            key, k_act, k_step = jax.random.split(key, 3)
            actions = jax.random.randint(k_act, (num_envs,), 0, n_actions)
            obs, state, reward, _, _, _ = venv.step(k_step, state, actions, params)
            acc = acc + jnp.sum(obs, dtype=jnp.uint32) + jnp.sum(reward).astype(jnp.uint32)
            return (state, key, acc), None

        (_, _, acc), _ = jax.lax.scan(body, (state, k_run, jnp.uint32(0)), None, num_steps)
        return acc

    return jax.jit(rollout)


def run(batch_sizes: list[int], num_steps: int, tasks: tuple[str, ...] | None = None,
        resets: tuple[str, ...] | None = None) -> Iterator[dict[str, Any]]:
    """Rows ``{task, num_envs, steps_per_s, compile_s, reset, device}``, compile time apart, yielded
    as each is measured (a benchmark cut short keeps the rows it finished).

    ``tasks`` x ``resets`` (preset names x ``auto``/``optimistic``) default to :data:`DEFAULT`.
    Optimistic rows (``OptimisticVecEnv``, 1/16 of the envs' levels generated per step) are named
    ``<task>/optimistic``.
    """
    if tasks is None and resets is None:
        variants = list(DEFAULT)
    else:
        variants = [(t, r) for t in (tasks or TASKS) for r in (resets or ("auto",))]
    for task, reset in variants:
        for n in batch_sizes:
            fn = make_rollout(task, n, num_steps, reset)
            key = jax.random.PRNGKey(0)
            t0 = time.perf_counter()
            compiled = fn.lower(key).compile()
            compile_s = time.perf_counter() - t0
            compiled(key).block_until_ready()  # warm-up
            t0 = time.perf_counter()
            compiled(jax.random.PRNGKey(1)).block_until_ready()
            dt = time.perf_counter() - t0
            yield {
                "task": task if reset == "auto" else f"{task}/{reset}",
                "num_envs": n,
                "steps_per_s": n * num_steps / dt,
                "compile_s": compile_s,
                "reset": reset,
                "device": jax.devices()[0].device_kind,
            }


def table(rows: list[dict[str, Any]]) -> str:
    """A Markdown table of benchmark rows."""
    lines = ["| task | num_envs | rendered steps/s | compile s | device |", "|---|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['task']} | {r['num_envs']} | {r['steps_per_s']:,.0f} | {r['compile_s']:.1f} | {r['device']} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[64, 1024, 4096, 16384])
    ap.add_argument("--num-steps", type=int, default=100)
    ap.add_argument("--tasks", nargs="+", help=f"preset names, e.g. {', '.join(TASKS)} (default: all games)")
    ap.add_argument("--resets", nargs="+", choices=list(RESETS), help="default: auto (and optimistic for maze)")
    args = ap.parse_args(argv)
    for t in args.tasks or ():
        registry.get_preset(t)  # unknown names fail before any compile
    tasks = tuple(args.tasks) if args.tasks else None
    resets = tuple(args.resets) if args.resets else None
    print(table(list(run(args.batch_sizes, args.num_steps, tasks, resets))))


if __name__ == "__main__":
    main()
