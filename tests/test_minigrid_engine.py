"""MiniGrid engine: rules, visibility and renders, checked against Farama minigrid step by step."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("minigrid")

from jaxrl_gen.envs.minigrid import engine as E  # noqa: E402
from jaxrl_gen.envs.minigrid.farama import make_farama, state_from_farama  # noqa: E402
from jaxrl_gen.envs.minigrid.parity import run_parity  # noqa: E402
from jaxrl_gen.envs.minigrid.render import render_full, render_pov  # noqa: E402


def _farama_process_vis(transparent: np.ndarray) -> np.ndarray:
    """MiniGrid's loop, transcribed on a boolean see-through array."""
    w, h = transparent.shape
    mask = np.zeros((w, h), bool)
    mask[w // 2, h - 1] = True
    for j in reversed(range(h)):
        for i in range(w - 1):
            if mask[i, j] and transparent[i, j]:
                mask[i + 1, j] = True
                if j > 0:
                    mask[i + 1, j - 1] = mask[i, j - 1] = True
        for i in reversed(range(1, w)):
            if mask[i, j] and transparent[i, j]:
                mask[i - 1, j] = True
                if j > 0:
                    mask[i - 1, j - 1] = mask[i, j - 1] = True
    return mask


def test_process_vis_matches_minigrid_loop():
    rng = np.random.default_rng(0)
    x = rng.random((3000, 7, 7)) < rng.uniform(0.2, 1.0, (3000, 1, 1))
    ours = np.asarray(jax.jit(jax.vmap(E.process_vis))(jnp.asarray(x)))
    ref = np.stack([_farama_process_vis(m) for m in x])
    assert np.array_equal(ours, ref)


def _room(w: int = 5, h: int = 5) -> np.ndarray:
    g = np.full((w, h), E.EMPTY, np.int32)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = E.WALL_CODE
    return g


_step = jax.jit(E.transition)


def _act(grid, pos, d, carrying, action):
    g, p, dd, c, goal, lava = _step(jnp.asarray(grid), jnp.asarray(pos, jnp.int32), jnp.int32(d), jnp.int32(carrying), jnp.int32(action))
    return np.asarray(g), tuple(np.asarray(p)), int(dd), int(c), bool(goal)


def test_rules_doors_keys_boxes():
    g = _room()
    g[3, 2] = E.door(E.RED, E.LOCKED)
    # locked: forward is blocked, toggle without a key or with a key of another colour does nothing
    assert _act(g, (2, 2), 0, 0, E.FORWARD)[1] == (2, 2)
    assert _act(g, (2, 2), 0, 0, E.TOGGLE)[0][3, 2] == g[3, 2]
    assert _act(g, (2, 2), 0, E.pack(E.KEY, E.BLUE), E.TOGGLE)[0][3, 2] == g[3, 2]
    # the right key unlocks and opens in one toggle and is kept; then forward enters the door cell
    g2, _, _, c, _ = _act(g, (2, 2), 0, E.pack(E.KEY, E.RED), E.TOGGLE)
    assert g2[3, 2] == E.door(E.RED, E.OPEN) and c == E.pack(E.KEY, E.RED)
    assert _act(g2, (2, 2), 0, c, E.FORWARD)[1] == (3, 2)
    # an unlocked door flips open/closed
    assert _act(g2, (2, 2), 0, 0, E.TOGGLE)[0][3, 2] == E.door(E.RED, E.CLOSED)
    # a box opens into its content; a picked-up box keeps it
    g[2, 3] = E.pack(E.BOX, E.GREY, 0, E.KEY, E.YELLOW)
    assert _act(g, (2, 2), 1, 0, E.TOGGLE)[0][2, 3] == E.pack(E.KEY, E.YELLOW)
    g3, _, _, c, _ = _act(g, (2, 2), 1, 0, E.PICKUP)
    assert g3[2, 3] == E.EMPTY and c == g[2, 3]
    # pickup needs an empty hand; drop only onto an empty cell; done does nothing
    assert _act(g, (2, 2), 1, E.pack(E.BALL, E.RED), E.PICKUP)[3] == E.pack(E.BALL, E.RED)
    assert _act(g, (2, 2), 0, E.pack(E.BALL, E.RED), E.DROP)[3] == E.pack(E.BALL, E.RED)  # door in front
    g4, _, _, c, _ = _act(g, (2, 2), 2, E.pack(E.BALL, E.RED), E.DROP)
    assert g4[1, 2] == E.pack(E.BALL, E.RED) and c == 0
    out = _act(g, (2, 2), 2, 0, E.DONE)
    assert np.array_equal(out[0], g) and out[1:4] == ((2, 2), 2, 0)
    # goal cells end the episode when entered
    g[1, 2] = E.GOAL_CODE
    assert _act(g, (2, 2), 2, 0, E.FORWARD)[4]


@pytest.mark.parametrize(
    "task,episodes",
    [("MultiRoom-N2-S4", 12), ("MultiRoomNoisyTV-N7-S4", 6), ("KeyCorridorS3R1", 10), ("ObstructedMaze-1Dlhb", 6)],
)
def test_parity_with_farama_on_copied_levels(task, episodes):
    rep = run_parity(task, episodes, seed0=1000, perturb=0.8)
    assert rep.mismatches == 0, rep.first_mismatch
    assert rep.steps > 0 and all(rep.events[f"action_{a}"] > 0 for a in range(7))


@pytest.mark.slow
def test_parity_with_farama_locked_doors_and_boxes():
    rep = run_parity("ObstructedMaze-2Dlhb", 6, seed0=2000, perturb=1.0)
    rep.merge(run_parity("KeyCorridorS3R3", 6, seed0=2000, perturb=1.0))
    assert rep.mismatches == 0, rep.first_mismatch
    assert rep.events["unlock"] > 0 and rep.events["pickup_ball"] + rep.events["success"] > 0


def test_observation_and_full_encoding_match_farama():
    f = make_farama("KeyCorridorS3R3")
    obs, _ = f.reset(seed=7)
    st = state_from_farama(f.unwrapped)
    env = E.MiniGridEnv(f.unwrapped.width, f.unwrapped.height, 270)
    assert np.array_equal(np.asarray(env.observe(st)), obs["image"])
    assert int(env.direction(st)) == obs["direction"]
    from minigrid.wrappers import FullyObsWrapper

    full = FullyObsWrapper(make_farama("KeyCorridorS3R3")).reset(seed=7)[0]["image"]
    assert np.array_equal(np.asarray(env.full_obs(st)), full)


def test_renders_are_pixel_identical_to_farama():
    f = make_farama("ObstructedMaze-1Dlhb", render_mode="rgb_array", tile_size=8)
    f.reset(seed=3)
    for a in (2, 1, 2, 3, 5):
        f.step(a)
    st = state_from_farama(f.unwrapped)
    assert np.array_equal(np.asarray(render_full(st, 8)), f.render())
    assert np.array_equal(np.asarray(render_pov(st, 8)), f.unwrapped.get_frame(tile_size=8, agent_pov=True))
