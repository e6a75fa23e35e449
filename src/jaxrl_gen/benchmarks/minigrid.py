"""Env steps/s of the MiniGrid tasks vs Farama minigrid, navix and xminigrid (random actions).

Ours: the preset's env under ``VecEnv(AutoReset(...))`` ("auto": every env regenerates a level on
every step and keeps it where its episode ended, so generation is paid in full) and under
``OptimisticVecEnv`` ("optimistic": ``ceil(num_envs / reset_ratio)`` fresh levels per step handed
to the envs that finished). One jitted ``lax.scan`` of ``num_steps`` steps from an already reset batch
(the first reset of every env is a one-off and runs untimed, for every library); observations
are summed so that nothing is optimised away; compile time is measured apart.

Peers, timed the same way (their own auto-reset): navix (its KeyCorridor; 7x7 first-person symbolic
observation), xminigrid (nearest task: ``UnlockPickUp`` for KeyCorridor, ``BlockedUnlockPickUp``
for ObstructedMaze, ``LockedRoom`` for MultiRoom; see ``PEERS``), and Farama minigrid (1 env, a
Python loop with ``reset`` on episode end). Missing peer packages are skipped.

    python -m jaxrl_gen.benchmarks.minigrid --batch-sizes 1 64 1024 --num-steps 200
"""

from __future__ import annotations

import argparse
import time
from typing import Any, Callable, Iterator

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs import registry
from jaxrl_gen.envs.wrappers import AutoReset, LevelSet, OptimisticVecEnv, VecEnv

TASKS = ("KeyCorridorS3R3", "ObstructedMaze-2Dlh", "MultiRoom-N12-S10")
#: task -> (navix id or None, xminigrid id or None): the task itself or its nearest neighbour
PEERS: dict[str, tuple[str | None, str | None]] = {
    "MultiRoom-N12-S10": ("Navix-FourRooms-v0", "MiniGrid-LockedRoom"),
    "KeyCorridorS3R3": ("Navix-KeyCorridorS3R3-v0", "MiniGrid-UnlockPickUp"),
    "ObstructedMaze-2Dlh": (None, "MiniGrid-BlockedUnlockPickUp"),
}
#: levels regenerated per step in the optimistic mode: num_envs / ratio. Random agents end an
#: episode about every max_steps (140-576) steps, so 32 still makes several times more levels than
#: episodes end; MultiRoom-N12-S10's generator needs ~14k room tries per level (Farama: ~0.15 s), so
#: it gets ratio 256 (num_envs / 256 levels per step, about what random play consumes)
RESET_RATIO = {"MultiRoom-N12-S10": 256, "default": 32}
#: the plain auto-reset regenerates every env's level on every step; MultiRoom-N12-S10 needs ~14k
#: room tries per level (as in Farama, ~0.15 s there), so that mode is only timed up to this size
AUTO_MAX_ENVS = {"MultiRoom-N12-S10": 64, "MultiRoom-N10-S10": 256}


def _time(fns: tuple[Callable, Callable], key: jax.Array) -> tuple[float, float]:
    """(seconds of the timed steps, compile seconds) of a ``(reset, steps)`` pair; the initial reset
    of every env runs apart, untimed (it is a one-off, and costly where levels are costly)."""
    reset, steps = fns
    state = jax.block_until_ready(jax.jit(reset)(key))
    t0 = time.perf_counter()
    compiled = jax.jit(steps).lower(state, key).compile()
    compile_s = time.perf_counter() - t0
    jax.block_until_ready(compiled(state, key))
    t0 = time.perf_counter()
    jax.block_until_ready(compiled(state, jax.random.PRNGKey(1)))
    return time.perf_counter() - t0, compile_s


def reset_ratio(task: str) -> int:
    return RESET_RATIO.get(task, RESET_RATIO["default"])


def ours_rollout(task: str, num_envs: int, num_steps: int, reset: str = "auto",
                 ratio: int | None = None) -> tuple[Callable, Callable]:
    """``(reset(key) -> state, steps(state, key) -> checksum)`` for our preset ``task``."""
    env, params = registry.make(task)
    levels = LevelSet(0, 0)
    if reset == "auto":
        venv = VecEnv(AutoReset(env, levels), num_envs)
    else:
        venv = OptimisticVecEnv(env, num_envs, levels, reset_ratio=ratio or reset_ratio(task))

    def steps(state, key):
        def body(carry, _):
            state, key, acc = carry
            key, ka, ks = jax.random.split(key, 3)
            a = jax.random.randint(ka, (num_envs,), 0, 7)
            obs, state, r, term, trunc, _ = venv.step(ks, state, a, params)
            return (state, key, acc + jnp.sum(obs, dtype=jnp.uint32) + jnp.sum(term | trunc, dtype=jnp.uint32)), None

        return jax.lax.scan(body, (state, key, jnp.uint32(0)), None, num_steps)[0][2]

    return (lambda key: venv.reset(key, params)[1]), steps


def navix_rollout(name: str, num_envs: int, num_steps: int, max_steps: int) -> tuple[Callable, Callable]:
    import navix as nx

    env = nx.make(name, max_steps=max_steps, observation_fn=nx.observations.symbolic_first_person)
    n_actions = len(env.action_set)

    def steps(ts, key):
        def body(carry, _):
            ts, key, acc = carry
            key, ka = jax.random.split(key)
            a = jax.random.randint(ka, (num_envs,), 0, n_actions)
            ts = jax.vmap(env.step)(ts, a)
            return (ts, key, acc + jnp.sum(ts.observation).astype(jnp.uint32)), None

        return jax.lax.scan(body, (ts, key, jnp.uint32(0)), None, num_steps)[0][2]

    return (lambda key: jax.vmap(env.reset)(jax.random.split(key, num_envs))), steps


def xminigrid_rollout(name: str, num_envs: int, num_steps: int) -> tuple[Callable, Callable]:
    import xminigrid
    from xminigrid.wrappers import GymAutoResetWrapper

    env, params = xminigrid.make(name)
    env = GymAutoResetWrapper(env)
    n_actions = env.num_actions(params)

    def steps(ts, key):
        def body(carry, _):
            ts, key, acc = carry
            key, ka = jax.random.split(key)
            a = jax.random.randint(ka, (num_envs,), 0, n_actions)
            ts = jax.vmap(env.step, in_axes=(None, 0, 0))(params, ts, a)
            return (ts, key, acc + jnp.sum(ts.observation).astype(jnp.uint32)), None

        return jax.lax.scan(body, (ts, key, jnp.uint32(0)), None, num_steps)[0][2]

    return (lambda key: jax.vmap(env.reset, in_axes=(None, 0))(params, jax.random.split(key, num_envs))), steps


def farama_steps_per_s(task: str, seconds: float = 3.0) -> float:
    from jaxrl_gen.envs.minigrid.farama import make_farama

    env = make_farama(task)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    n, t0, seed = 0, time.perf_counter(), 1
    while time.perf_counter() - t0 < seconds:
        _, _, term, trunc, _ = env.step(int(rng.integers(7)))
        n += 1
        if term or trunc:
            env.reset(seed=seed)
            seed += 1
    return n / (time.perf_counter() - t0)


def run(batch_sizes: list[int], num_steps: int, tasks: tuple[str, ...] = TASKS,
        resets: tuple[str, ...] = ("auto", "optimistic"), peers: bool = True) -> Iterator[dict[str, Any]]:
    """Rows ``{task, library, num_envs, steps_per_s, compile_s, stands_in_for, device}``, yielded as
    each is measured (a benchmark cut short keeps what it finished); our optimistic rows name their
    reset ratio in ``library`` (``jaxrl_gen/optimistic-32``)."""
    device = jax.devices()[0].device_kind

    def row(task, library, n, dt_compile, stands_in=""):
        dt, compile_s = dt_compile
        return {"task": task, "library": library, "num_envs": n, "steps_per_s": n * num_steps / dt,
                "compile_s": compile_s, "stands_in_for": stands_in, "device": device}

    key = jax.random.PRNGKey(0)
    for task in tasks:
        for reset in resets:
            for n in batch_sizes:
                if reset == "auto" and n > AUTO_MAX_ENVS.get(task, n):
                    continue
                lib = "jaxrl_gen/auto" if reset == "auto" else f"jaxrl_gen/optimistic-{reset_ratio(task)}"
                yield row(task, lib, n, _time(ours_rollout(task, n, num_steps, reset), key))
        if not peers:
            continue
        nav, xmg = PEERS.get(task, (None, None))
        _, params = registry.make(task)
        for lib, name, make in (("navix", nav, lambda n: navix_rollout(nav, n, num_steps, int(params.max_steps))),
                                ("xminigrid", xmg, lambda n: xminigrid_rollout(xmg, n, num_steps))):
            if name is None:
                continue
            try:
                for n in batch_sizes:
                    yield row(name, lib, n, _time(make(n), key), task)
            except ImportError:
                pass
        try:
            yield {"task": task, "library": "farama", "num_envs": 1, "steps_per_s": farama_steps_per_s(task),
                   "compile_s": 0.0, "stands_in_for": "", "device": "python"}
        except ImportError:
            pass


def table(rows: list[dict[str, Any]]) -> str:
    lines = ["| task | library | envs | steps/s | compile s | stands in for |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['task']} | {r['library']} | {r['num_envs']} | {r['steps_per_s']:,.0f} | "
                     f"{r['compile_s']:.1f} | {r['stands_in_for']} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--batch-sizes", type=int, nargs="+", default=[1, 64, 1024, 4096, 16384])
    ap.add_argument("--num-steps", type=int, default=200)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS))
    ap.add_argument("--resets", nargs="+", default=["auto", "optimistic"], choices=["auto", "optimistic"])
    ap.add_argument("--no-peers", action="store_true")
    args = ap.parse_args()
    print(f"device: {jax.devices()[0].device_kind}; {args.num_steps} steps per env, random actions")
    for r in run(args.batch_sizes, args.num_steps, tuple(args.tasks), tuple(args.resets), not args.no_peers):
        print(table([r]).splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
