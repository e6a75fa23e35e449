"""MiniGrid level generators: presets, fixed shapes under jit/vmap, solvability, Farama statistics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_gen.envs import registry
from jaxrl_gen.envs.minigrid import engine as E
from jaxrl_gen.envs.minigrid.analysis import level_stats, solvable
from jaxrl_gen.envs.wrappers import AutoReset, LevelSet, VecEnv

TASKS = {
    "MultiRoom-N7-S4": 140, "MultiRoomNoisyTV-N7-S4": 140, "MultiRoom-N10-S6": 200, "KeyCorridorS3R3": 270, "KeyCorridorS6R3": 1080,
    "ObstructedMaze-1Dlhb": 288, "ObstructedMaze-2Dlh": 576, "ObstructedMaze-Full": 3600,
}


def _levels(name: str, n: int, start: int = 0):
    env, params = registry.make(name)
    obs, st = jax.jit(jax.vmap(lambda lv: env.reset_to_level(lv, params)))(jnp.arange(start, start + n))
    return env, params, obs, jax.device_get(st)


def test_every_minigrid_preset_is_registered_with_its_ids():
    names = [n for n in registry.names() if n.startswith("MiniGrid-")]
    assert len(names) == 9 + 1 + 6 + 9
    for n in names:
        p = registry.get_preset(n)
        assert registry.get_preset(p.aliases[0]) is p
    sizes = {"N2-S4": 2, "N4-S5": 6, "N6": 6, "N7-S4": 7, "N7-S8": 7, "N10-S4": 10, "N10-S6": 10, "N10-S10": 10, "N12-S10": 12}
    for short, rooms in sizes.items():
        env, params = registry.make(f"MultiRoom-{short}")
        assert params.max_steps == 20 * rooms and env.width == env.height == 25


@pytest.mark.parametrize("name", list(TASKS))
def test_levels_are_pure_fixed_shape_and_solvable(name):
    env, params, obs, st = _levels(name, 48)
    assert params.max_steps == TASKS[name]
    assert obs.shape == (48, 7, 7, 3) and obs.dtype == jnp.uint8
    assert st.grid.shape == (48, env.width, env.height)
    again = jax.device_get(jax.jit(lambda lv: env.reset_to_level(lv, params))(5)[1])
    assert np.array_equal(again.grid, st.grid[5]) and np.array_equal(again.pos, st.pos[5])
    assert len({st.grid[i].tobytes() for i in range(48)}) > 40  # levels differ
    for i in range(48):
        g, pos = st.grid[i], tuple(st.pos[i])
        assert g[pos] == E.EMPTY or (g[pos] & 15) == E.DOOR
        assert solvable(g, pos, int(st.target[i])), f"{name} level {i} unsolvable"
    if "NoisyTV" in name:
        assert all(((st.grid[i] & 15) == E.BALL).sum() == 1 for i in range(48))


def test_multiroom_room_chains_are_complete_for_the_big_layouts():
    env, _ = registry.make("MultiRoom-N12-S10")
    ch = jax.device_get(jax.jit(jax.vmap(env.rooms))(jnp.arange(16)))
    assert (ch["count"] == 12).all()
    top, size = ch["top"], ch["size"]
    assert ((size >= 4) & (size <= 10)).all() and (top >= 0).all()
    assert (top[..., 0] + size[..., 0] <= 25).all() and (top[..., 1] + size[..., 1] < 25).all()


def test_multiroom_layouts_do_not_depend_on_the_sampler_speed_settings():
    """Lanes and tries per iteration change how the rejection loop runs, never the layout."""
    from jaxrl_gen.envs.minigrid.multiroom import room_chain

    keys = jax.random.split(jax.random.PRNGKey(3), 24)
    outs = [jax.device_get(jax.jit(jax.vmap(lambda k: room_chain(k, 10, 10, 25, 25, lanes, per)))(keys))
            for lanes, per in [(8, 1), (64, 8), (16, 2)]]
    for o in outs[1:]:
        for f in ("top", "size", "entry", "count"):
            assert np.array_equal(o[f], outs[0][f]), f
    assert (outs[0]["count"] == 10).all()
    assert outs[1]["iters"].mean() < outs[0]["iters"].mean() / 4  # fewer serial iterations
    with pytest.raises(ValueError, match="divide 8"):
        room_chain(keys[0], 4, 5, 25, 25, 8, 3)


@pytest.mark.parametrize("name,keys", [("KeyCorridorS3R3", ("doors", "path_length", "walls")),
                                       ("MultiRoom-N7-S8", ("walls", "empty", "path_length"))])
def test_level_statistics_match_farama(name, keys):
    """Level statistics over 300 seeds agree with Farama's generator within 4 standard errors."""
    pytest.importorskip("minigrid")
    from jaxrl_gen.envs.minigrid.farama import grid_codes, make_farama, target_code

    n = 300
    _, _, _, st = _levels(name, n)
    ours = [level_stats(st.grid[i], tuple(st.pos[i]), int(st.target[i])) for i in range(n)]
    f = make_farama(name)
    ref = []
    for seed in range(n):
        f.reset(seed=seed)
        u = f.unwrapped
        ref.append(level_stats(grid_codes(u), tuple(int(v) for v in u.agent_pos), target_code(u)))
    for k in keys:
        a, b = np.array([o[k] for o in ours], float), np.array([o[k] for o in ref], float)
        se = np.sqrt(a.var() / n + b.var() / n)
        assert abs(a.mean() - b.mean()) < 4 * se + 1e-9, (k, a.mean(), b.mean())


def test_auto_reset_vec_env_runs_under_jit():
    env, params = registry.make("KeyCorridorS3R1")
    vec = VecEnv(AutoReset(env, LevelSet(num_levels=10)), 4)
    obs, st = jax.jit(vec.reset)(jax.random.PRNGKey(0), params)

    def body(carry, key):
        st = carry
        ka, ks = jax.random.split(key)
        a = jax.random.randint(ka, (4,), 0, 7)
        obs, st, r, term, trunc, info = vec.step(ks, st, a, params)
        return st, (r, term | trunc)

    _, (r, done) = jax.jit(lambda s, k: jax.lax.scan(body, s, jax.random.split(k, 300)))(st, jax.random.PRNGKey(1))
    assert done.sum() >= 4  # every env truncates at 108 steps at the latest
    assert (np.asarray(r) >= 0).all() and (np.asarray(r) <= 1).all()
