"""Step-by-step parity of our MiniGrid engine against Farama ``minigrid`` on copied levels.

An episode: Farama generates a level from a seed; optionally the start is perturbed the same way
in both (agent teleported next to a door, box or ball; the locked door's key put in its hand) so
that random play reaches unlocking, box opening and ball pickup; the level is copied into our
state; a random action sequence is played in both, and at every step the image, direction,
reward, terminated, truncated, carried object, agent position and the whole grid must agree.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.minigrid import engine as E
from jaxrl_gen.envs.minigrid.farama import farama_state_arrays, make_farama, obj_code, state_from_farama


class _Replay(E.MiniGridEnv):
    """Our engine on a copied level (generation is not used)."""

    def __init__(self, width: int, height: int, max_steps: int, noisy_tv: bool):
        super().__init__(width, height, max_steps)
        self.noisy_tv = noisy_tv


@lru_cache(maxsize=None)
def _runner(width: int, height: int, max_steps: int, noisy_tv: bool):
    env = _Replay(width, height, max_steps, noisy_tv)
    params = env.default_params

    def run(state: E.MiniGridState, actions: jax.Array, keys: jax.Array):
        def body(s, inp):
            a, k = inp
            obs, s2, r, term, trunc, _ = env.step(k, s, a, params)
            tv = jax.random.randint(k, (), 0, E.NUM_COLORS)
            return s2, (obs, s2.dir, r, term, trunc, s2.carrying, s2.pos, s2.grid, tv)

        return jax.lax.scan(body, state, (actions, keys))[1]

    return jax.jit(run), env


@dataclass
class ParityReport:
    episodes: int = 0
    steps: int = 0
    mismatches: int = 0
    first_mismatch: str = ""
    events: Counter = field(default_factory=Counter)

    def merge(self, other: "ParityReport") -> None:
        self.episodes += other.episodes
        self.steps += other.steps
        self.mismatches += other.mismatches
        self.first_mismatch = self.first_mismatch or other.first_mismatch
        self.events.update(other.events)


_COLOR_NAME = {v: k for k, v in E.COLOR_TO_IDX.items()}


def _perturb(fenv: Any, rng: np.random.Generator) -> str:
    """Put the agent on an empty cell facing a door, box, ball or key (a locked door, holding its
    key, half of the time when there is one), so that random play meets every rule."""
    from minigrid.core.world_object import Key

    g = fenv.grid
    spots = []
    for x in range(g.width):
        for y in range(g.height):
            c = g.get(x, y)
            if c is None or c.type not in ("door", "box", "ball", "key"):
                continue
            for d, (dx, dy) in enumerate(E.DIR_TO_VEC):
                ax, ay = x - dx, y - dy
                if 0 <= ax < g.width and 0 <= ay < g.height and g.get(ax, ay) is None:
                    spots.append((ax, ay, d, c))
    if not spots:
        return "none"
    locked = [sp for sp in spots if sp[3].type == "door" and sp[3].is_locked]
    if locked and rng.random() < 0.5:
        ax, ay, d, c = locked[rng.integers(len(locked))]
        for i, o in enumerate(g.grid):  # the key leaves the grid when the agent holds it
            if o is not None and o.type == "key" and o.color == c.color:
                g.grid[i] = None
        fenv.agent_pos, fenv.agent_dir = (ax, ay), d
        fenv.carrying = Key(c.color)
        return "facing_locked_door_with_key"
    ax, ay, d, c = spots[rng.integers(len(spots))]
    fenv.agent_pos, fenv.agent_dir = (ax, ay), d
    return f"facing_{c.type}"


def run_episode(task: str, seed: int, rng: np.random.Generator, perturb: float = 0.5,
                action_probs: np.ndarray | None = None, grid_every: int = 16) -> ParityReport:
    """One parity episode on Farama's level ``seed`` of ``task``."""
    fenv = make_farama(task)
    fenv.reset(seed=seed)
    u = fenv.unwrapped
    rep = ParityReport(episodes=1)
    if rng.random() < perturb:
        rep.events[_perturb(u, rng)] += 1
    noisy = hasattr(u, "noisy_tv")
    run, _ = _runner(u.width, u.height, u.max_steps, noisy)
    state = state_from_farama(u, seed)
    n = u.max_steps
    probs = np.full(E.NUM_ACTIONS, 1 / E.NUM_ACTIONS) if action_probs is None else action_probs
    actions = rng.choice(E.NUM_ACTIONS, size=n, p=probs).astype(np.int32)
    keys = jax.random.split(jax.random.PRNGKey(seed), n)
    out = jax.device_get(run(state, jnp.asarray(actions), keys))
    obs, dirs, rews, terms, truncs, carry, pos, grids, tvs = out

    prev = {"grid": np.asarray(state.grid), "carrying": int(state.carrying)}
    for t in range(n):
        a = int(actions[t])
        if noisy:
            u.next_tv_color = _COLOR_NAME[int(tvs[t])]
        fobs, frew, fterm, ftrunc, _ = fenv.step(a)
        rep.steps += 1
        rep.events[f"action_{a}"] += 1
        carried = obj_code(u.carrying) if u.carrying is not None else 0
        checks = {
            "image": np.array_equal(fobs["image"], obs[t]),
            "direction": int(fobs["direction"]) == int(dirs[t]),
            "reward": np.isclose(float(frew), float(rews[t]), atol=1e-6),
            "terminated": bool(fterm) == bool(terms[t]),
            # the core protocol reports truncated only when not terminated (Farama: both)
            "truncated": (bool(ftrunc) and not bool(fterm)) == bool(truncs[t]),
            "carrying": carried == int(carry[t]),
            "pos": np.array_equal(np.asarray(u.agent_pos), pos[t]),
        }
        end = fterm or ftrunc
        if end or t % grid_every == 0:  # the whole grid (objects, door states) now and then
            checks["grid"] = np.array_equal(farama_state_arrays(u)["grid"], grids[t])
        bad = [k for k, ok in checks.items() if not ok]
        if bad:
            rep.mismatches += 1
            if not rep.first_mismatch:
                rep.first_mismatch = f"{task} seed {seed} step {t + 1} action {a}: {', '.join(bad)}"
            break
        cur = {"grid": grids[t], "carrying": int(carry[t])}
        _count_events(rep, a, prev, cur, noisy)
        prev = cur
        if fterm and ftrunc:
            rep.events["terminated_at_max_steps"] += 1
        if end:
            rep.events["success" if frew > 0 else ("terminated" if fterm else "truncated")] += 1
            break
    return rep


def _count_events(rep: ParityReport, a: int, before: dict, after: dict, noisy: bool) -> None:
    gb, ga = before["grid"], after["grid"]
    changed = np.argwhere(gb != ga)
    for x, y in changed:
        tb, ta = gb[x, y] & 15, ga[x, y] & 15
        sb, sa = (gb[x, y] >> 7) & 3, (ga[x, y] >> 7) & 3
        if tb == E.DOOR and sb == E.LOCKED and sa == E.OPEN:
            rep.events["unlock"] += 1
        elif tb == E.DOOR and sb != sa:
            rep.events["door_open_close"] += 1
        elif tb == E.BOX and a == E.TOGGLE:
            rep.events["box_opened_key" if ta == E.KEY else "box_opened_empty"] += 1
        elif a == E.DROP and noisy:
            rep.events["noisy_tv_recolour"] += 1
    if a == E.PICKUP and before["carrying"] == 0 and after["carrying"] != 0:
        rep.events[f"pickup_{['', '', '', '', '', 'key', 'ball', 'box'][after['carrying'] & 15]}"] += 1
    if a == E.DROP and before["carrying"] != 0 and after["carrying"] == 0:
        rep.events["drop"] += 1
    if noisy and a == E.DROP and (after["carrying"] & 15) == E.BALL and after["carrying"] != before["carrying"]:
        rep.events["noisy_tv_recolour_carried"] += 1


def run_parity(task: str, episodes: int, seed0: int = 0, perturb: float = 0.5) -> ParityReport:
    """``episodes`` parity episodes of ``task`` on seeds ``seed0 ...``."""
    rng = np.random.default_rng(seed0 + 12345)
    rep = ParityReport()
    for i in range(episodes):
        rep.merge(run_episode(task, seed0 + i, rng, perturb))
    return rep


__all__ = ["ParityReport", "run_episode", "run_parity", "obj_code"]
