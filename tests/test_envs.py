"""Protocol conformance for every registered environment, and the shared wrappers."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_gen.envs.registry import UnknownNameError, get_preset, make, names
from jaxrl_gen.envs.spaces import Box, Discrete
from jaxrl_gen.envs.wrappers import AutoReset, EpisodeStats, LevelSet, OptimisticVecEnv, PooledVecEnv, VecEnv


@pytest.mark.parametrize("name", names())
def test_protocol_conformance(name):
    env, params = make(name)
    obs_space, act_space = env.observation_space(params), env.action_space(params)
    assert isinstance(obs_space, (Box, Discrete)) and isinstance(act_space, (Box, Discrete))
    chex.clear_trace_counter()
    reset = jax.vmap(chex.assert_max_traces(lambda k, p: env.reset(k, p), n=1), in_axes=(0, None))
    step = jax.vmap(chex.assert_max_traces(lambda k, s, a, p: env.step(k, s, a, p), n=1), in_axes=(0, 0, 0, None))

    @jax.jit
    def play(key, params):
        """reset, then two steps with random actions (one compile for reset and step)."""
        keys = jax.random.split(key, 3)
        obs0, state = reset(keys, params)

        def body(state, k):
            action = jax.vmap(act_space.sample)(jax.random.split(k, 3))
            out = step(jax.random.split(k, 3), state, action, params)
            return out[1], out

        state, outs = jax.lax.scan(body, state, jax.random.split(keys[0], 2))
        return obs0, state, outs

    obs0, state, (obs, _, reward, term, trunc, info) = play(jax.random.PRNGKey(0), params)
    # other keys and other (traced) params values: the same compiled program
    play(jax.random.PRNGKey(1), params.replace(max_steps=params.max_steps + 1))
    assert obs0.shape == (3,) + obs_space.shape and obs0.dtype == obs_space.dtype
    assert obs.shape == (2, 3) + obs_space.shape and obs.dtype == obs_space.dtype
    assert reward.shape == (2, 3) and reward.dtype == jnp.float32
    assert term.dtype == jnp.bool_ and trunc.dtype == jnp.bool_
    assert bool(jnp.all(state.time == 2))
    if isinstance(obs_space, Box):
        assert bool(obs_space.contains(obs0[0])), "observation outside its space"
    # a level is a pure function of its seed
    o1, _ = jax.jit(env.reset_to_level)(jnp.int32(123), params)
    o2, _ = env.reset_to_level(jnp.int32(123), params)
    np.testing.assert_array_equal(o1, o2)


def test_unknown_env_lists_choices_and_suggests():
    with pytest.raises(UnknownNameError) as e:
        make("GridNav-5x6")
    assert "Did you mean" in str(e.value) and "GridNav-5x5" in str(e.value)
    with pytest.raises(UnknownNameError) as e:
        make("gridnav", sizee=3)
    assert "size" in str(e.value) and "max_steps" in str(e.value)


def test_overrides_reach_static_and_params():
    env, params = make("gridnav", size=3, max_steps=7)
    assert env.size == 3 and int(params.max_steps) == 7


def _stack(levels, n=8):
    env, params = make("gridnav")
    return VecEnv(AutoReset(EpisodeStats(env), levels), n), params


def test_truncation_is_not_termination_and_auto_reset_keeps_final_obs():
    venv, params = _stack(LevelSet(0, 0))
    params = params.replace(max_steps=3)
    obs, state = venv.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(venv.step)
    # action 0 (right) repeated: some envs hit the goal, the rest truncate at t=3
    for t in range(3):
        prev_obs = obs
        obs, state, reward, term, trunc, info = step(jax.random.PRNGKey(t), state, jnp.zeros(8, jnp.int32), params)
    ep = info["episode"]
    assert bool(jnp.all(ep["done"][trunc])) and not bool(jnp.any(term & trunc))
    assert bool(jnp.any(trunc)), "some episode must truncate"
    # after the reset the env starts at time 0; the final obs is the pre-reset observation
    done = term | trunc
    assert bool(jnp.all(state.env_state.time[done] == 0))
    # the final observation is the one stepped into: the agent cell moved right (or stayed at the wall)
    size = venv.env.unwrapped.size
    for i in np.where(np.asarray(done))[0]:
        before = int(np.argmax(np.asarray(prev_obs[i])[: size * size]))
        after = int(np.argmax(np.asarray(info["final_obs"][i])[: size * size]))
        assert after == before + 1 or (before % size == size - 1 and after == before)
    np.testing.assert_array_equal(np.asarray(info["final_obs"][~done]), np.asarray(obs[~done]))
    assert bool(jnp.all(ep["length"][trunc] == 3))


def test_level_sets_follow_procgen_protocol():
    train = LevelSet(num_levels=10, start_level=5)
    lv = train.sample(jax.random.PRNGKey(0), (2000,))
    assert int(lv.min()) >= 5 and int(lv.max()) < 15 and len(np.unique(lv)) == 10
    full = get_preset("gridnav").test_levels(train, "full")
    assert full == LevelSet(0, 0)
    disjoint = get_preset("gridnav").test_levels(train, "disjoint")
    lv_test = disjoint.sample(jax.random.PRNGKey(1), (2000,))
    assert int(lv_test.min()) >= 15 and not bool(jnp.any(train.contains(lv_test)))
    with pytest.raises(ValueError):
        LevelSet(-1, 0)


def test_training_envs_only_see_training_levels():
    venv, params = _stack(LevelSet(3, 100), n=16)
    obs, state = venv.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(venv.step)
    seen = set(np.asarray(state.env_state.level).tolist())
    for t in range(40):
        obs, state, *_ = step(jax.random.PRNGKey(t), state, jnp.full(16, t % 4, jnp.int32), params)
        seen |= set(np.asarray(state.env_state.level).tolist())
    assert seen <= {100, 101, 102} and len(seen) == 3


def test_optimistic_reset_generates_only_a_fraction_and_keeps_stats():
    env, params = make("gridnav")
    venv = OptimisticVecEnv(EpisodeStats(env), 16, LevelSet(0, 0), reset_ratio=8)
    assert venv.num_resets == 2
    params = params.replace(max_steps=2)
    obs, state = venv.reset(jax.random.PRNGKey(0), params)
    step = jax.jit(venv.step)
    obs, state, r, term, trunc, info = step(jax.random.PRNGKey(1), state, jnp.zeros(16, jnp.int32), params)
    obs, state, r, term, trunc, info = step(jax.random.PRNGKey(2), state, jnp.zeros(16, jnp.int32), params)
    done = np.asarray(term | trunc)
    assert done.all()  # every env truncates at step 2
    # only 2 fresh levels were generated for the 16 finished envs
    assert len(np.unique(np.asarray(state.env_state.level))) <= 2
    assert bool(jnp.all(state.episode_return == 0)) and bool(jnp.all(state.env_state.time == 0))
    np.testing.assert_array_equal(info["episode"]["length"], 2)


def test_level_pool_hands_out_distinct_levels_in_order_then_wraps():
    env, params = make("gridnav")
    params = params.replace(max_steps=2)
    venv = PooledVecEnv(EpisodeStats(env), 8, LevelSet(0, 0), pool_size=12)
    obs, state = venv.reset(jax.random.PRNGKey(0), params)
    pool = venv.new_pool(jax.random.PRNGKey(5), params)
    pool_levels = np.asarray(pool.state.env_state.level)
    assert len(np.unique(pool_levels)) == 12
    step = jax.jit(venv.step_pool)
    a = jnp.zeros(8, jnp.int32)
    levels, drawn = [], 0
    for t in range(6):  # every env truncates every 2nd step: 3 rounds of 8 resets from a pool of 12
        (obs, state, r, term, trunc, info), pool = step(jax.random.PRNGKey(t), state, a, params, pool)
        done = np.asarray(term | trunc)
        if done.any():
            lv = np.asarray(state.env_state.level)[done]
            np.testing.assert_array_equal(lv, pool_levels[(drawn + np.arange(done.sum())) % 12])
            np.testing.assert_array_equal(np.asarray(obs)[done], np.asarray(pool.obs)[(drawn + np.arange(done.sum())) % 12])
            drawn += int(done.sum())
            levels.append(lv)
        assert int(pool.used) == drawn
    assert drawn == 24 and len(np.unique(levels[0])) == 8  # envs finishing together get different levels
    assert bool(jnp.all(state.episode_return == 0)) and bool(jnp.all(state.env_state.time == 0))
    with pytest.raises(TypeError, match="step_pool"):
        venv.step(jax.random.PRNGKey(0), state, a, params)


def test_episode_stats_report_return_length_success():
    env, params = make("gridnav", size=2, max_steps=10)
    e = EpisodeStats(env)
    # level search: find a level where moving right reaches the goal in one step
    for lvl in range(50):
        obs, s = e.reset_to_level(jnp.int32(lvl), params)
        _, s2, r, term, trunc, info = e.step(jax.random.PRNGKey(0), s, jnp.int32(0), params)
        if bool(term):
            assert bool(info["episode"]["done"]) and bool(info["episode"]["success"])
            np.testing.assert_allclose(info["episode"]["return"], 1 - 0.9 * 1 / 10, rtol=1e-6)
            assert int(info["episode"]["length"]) == 1 and float(s2.episode_return) == 0.0
            return
    pytest.fail("no one-step level found")
