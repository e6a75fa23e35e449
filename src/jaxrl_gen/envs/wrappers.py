"""Wrappers written once for every environment: level sampling, episode statistics, auto-reset.

Typical stacks (:func:`vec_env` picks one from the trainer's settings)::

    VecEnv(AutoReset(EpisodeStats(env), levels), num_envs)         # reset in the same step
    OptimisticVecEnv(EpisodeStats(env), num_envs, levels, ratio)  # expensive generators
    PooledVecEnv(EpisodeStats(env), num_envs, levels, pool_size)  # levels generated per rollout

Auto-reset keeps the pre-reset observation in ``info["final_obs"]`` so that a learner can
bootstrap through truncation (``truncated`` is never folded into ``terminated``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_gen.envs.core import Environment

INT32_MAX = int(jnp.iinfo(jnp.int32).max)


@dataclass(frozen=True)
class LevelSet:
    """Procgen's level protocol: levels ``[start_level, start_level + num_levels)``.

    ``num_levels = 0`` means the full distribution, ``[start_level, 2**31 - 1)``; with
    ``start_level = 0`` that is Procgen's behaviour. A disjoint test range is
    ``LevelSet(num_levels=0, start_level=train.start_level + train.num_levels)``.
    """

    num_levels: int = 0
    start_level: int = 0

    def __post_init__(self) -> None:
        if self.num_levels < 0 or self.start_level < 0:
            raise ValueError(f"num_levels and start_level must be >= 0, got {self}")
        if self.start_level + self.num_levels >= INT32_MAX:
            raise ValueError(f"levels must stay below 2**31 - 1, got {self}")

    def sample(self, key: jax.Array, shape: tuple[int, ...] = ()) -> jax.Array:
        span = self.num_levels if self.num_levels > 0 else INT32_MAX - self.start_level
        return self.start_level + jax.random.randint(key, shape, 0, span, dtype=jnp.int32)

    def contains(self, level: jax.Array) -> jax.Array:
        hi = self.start_level + self.num_levels if self.num_levels > 0 else INT32_MAX
        return jnp.logical_and(level >= self.start_level, level < hi)


class Wrapper(Environment):
    """Forwards everything to the wrapped environment."""

    def __init__(self, env: Environment):
        self.env = env
        self.name = env.name

    @property
    def default_params(self):
        return self.env.default_params

    @property
    def unwrapped(self) -> Environment:
        return getattr(self.env, "unwrapped", self.env)

    def observation_space(self, params):
        return self.env.observation_space(params)

    def action_space(self, params):
        return self.env.action_space(params)

    def reset_to_level(self, level, params=None):
        return self.env.reset_to_level(level, params)

    def step(self, key, state, action, params=None):
        return self.env.step(key, state, action, params)

    def __getattr__(self, name: str) -> Any:
        # only reached for attributes the wrapper lacks (e.g. render functions of the base env)
        if name == "env":
            raise AttributeError(name)
        return getattr(self.env, name)


@struct.dataclass
class StatsState:
    env_state: Any
    episode_return: jax.Array
    episode_length: jax.Array

    @property
    def level(self) -> jax.Array:
        return self.env_state.level

    @property
    def time(self) -> jax.Array:
        return self.env_state.time


class EpisodeStats(Wrapper):
    """Accumulates return and length; on the step that ends an episode it reports them in
    ``info["episode"]`` = dict(done, return, length, success)."""

    def reset_to_level(self, level, params=None):
        obs, state = self.env.reset_to_level(level, params)
        return obs, StatsState(state, jnp.zeros((), jnp.float32), jnp.zeros((), jnp.int32))

    def step(self, key, state: StatsState, action, params=None):
        obs, env_state, reward, term, trunc, info = self.env.step(key, state.env_state, action, params)
        ret = state.episode_return + reward
        length = state.episode_length + 1
        done = jnp.logical_or(term, trunc)
        info = dict(info)
        info["episode"] = {
            "done": done,
            "return": ret,
            "length": length,
            "success": jnp.asarray(info.get("success", term & (reward > 0)), jnp.bool_),
        }
        new = StatsState(env_state, ret * (1 - done), length * (1 - done))
        return obs, new, reward, term, trunc, info


def _select(pred: jax.Array, a: Any, b: Any) -> Any:
    return jax.tree_util.tree_map(lambda x, y: jnp.where(pred, x, y), a, b)


class AutoReset(Wrapper):
    """Resets a finished episode within the same step onto a level drawn from ``levels``.

    ``reset(key, params)`` also draws from ``levels``. ``info["final_obs"]`` and
    ``info["final_state"]`` hold the last observation and state of the finished episode (equal to
    ``obs`` and the new state when the episode goes on); unused, they cost nothing under jit.
    """

    def __init__(self, env: Environment, levels: LevelSet = LevelSet()):
        super().__init__(env)
        self.levels = levels

    def reset(self, key, params=None):
        return self.env.reset_to_level(self.levels.sample(key), params)

    def step(self, key, state, action, params=None):
        k_step, k_level = jax.random.split(key)
        obs, state_st, reward, term, trunc, info = self.env.step(k_step, state, action, params)
        done = jnp.logical_or(term, trunc)
        obs_re, state_re = self.env.reset_to_level(self.levels.sample(k_level), params)
        return (_select(done, obs_re, obs), _select(done, state_re, state_st), reward, term, trunc,
                _final(info, obs, state_st))


class VecEnv:
    """``num_envs`` copies of a (auto-resetting) single environment, vmapped; params shared."""

    def __init__(self, env: Environment, num_envs: int):
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.env = env
        self.num_envs = num_envs

    @property
    def default_params(self):
        return self.env.default_params

    def observation_space(self, params):
        return self.env.observation_space(params)

    def action_space(self, params):
        return self.env.action_space(params)

    def reset(self, key, params=None):
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.reset, in_axes=(0, None))(keys, params)

    def step(self, key, state, action, params=None):
        keys = jax.random.split(key, self.num_envs)
        return jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(keys, state, action, params)

    def new_pool(self, key, params=None) -> "LevelPool | None":
        """Levels for the next rollout, generated ahead (None: this vec env resets as it goes)."""
        return None

    def step_pool(self, key, state, action, params, pool):
        """``step`` that may hand out levels from ``pool``; returns ``(step outputs, pool)``."""
        return self.step(key, state, action, params), pool


class _BatchedResetVecEnv(VecEnv):
    """A vec env that makes new levels in batches (``_fresh``) and hands them to finished envs."""

    def __init__(self, env: Environment, num_envs: int, levels: LevelSet):
        super().__init__(env, num_envs)
        self.levels = levels

    def _fresh(self, key, n: int, params) -> tuple[Any, Any]:
        """Initial observations and states ``[n, ...]`` of ``n`` levels drawn from ``levels``."""
        return jax.vmap(self.env.reset_to_level, in_axes=(0, None))(self.levels.sample(key, (n,)), params)

    def reset(self, key, params=None):
        return self._fresh(key, self.num_envs, params)


class OptimisticVecEnv(_BatchedResetVecEnv):
    """Batched auto-reset that generates only ``ceil(num_envs / reset_ratio)`` new levels per step
    and hands them to the envs that finished (as in Craftax's optimistic reset).

    When more envs finish in one step than levels were generated, some receive the same level
    (and the same initial state): the price of not paying a full reset per env per step.
    """

    def __init__(self, env: Environment, num_envs: int, levels: LevelSet = LevelSet(), reset_ratio: int = 16):
        super().__init__(env, num_envs, levels)
        if reset_ratio < 1:
            raise ValueError(f"reset_ratio must be >= 1, got {reset_ratio}")
        self.num_resets = max(1, -(-num_envs // reset_ratio))

    def step(self, key, state, action, params=None):
        k_step, k_level = jax.random.split(key)
        obs, state_st, reward, term, trunc, info = super().step(k_step, state, action, params)
        done = jnp.logical_or(term, trunc)
        fresh = self._fresh(k_level, self.num_resets, params)
        new_obs, new_state = _hand_out(done, jnp.int32(0), fresh, obs, state_st)
        return new_obs, new_state, reward, term, trunc, _final(info, obs, state_st)


class LevelPool(struct.PyTreeNode):
    """Levels generated ahead (initial observations and states ``[Q, ...]``) and how many of them
    have been handed out (``used``; past ``Q`` they are handed out again from the first)."""

    obs: Any
    state: Any
    used: jax.Array


class PooledVecEnv(_BatchedResetVecEnv):
    """Batched auto-reset from a pool of ``pool_size`` levels generated in one batch per rollout.

    The trainer calls ``new_pool`` once before each rollout and passes the pool through
    ``step_pool``; the j-th env to finish in the rollout takes pool level j. One large batch costs
    far fewer serial steps than a few levels every step (generators with rejection loops, e.g.
    MultiRoom's, pay per loop iteration on a GPU), and unlike ``OptimisticVecEnv`` the envs that
    finish in the same step get different levels. Should more than ``pool_size`` episodes end in one
    rollout, the pool is handed out again from its first level (``pool.used`` tells how many were
    taken; size it above ``num_envs * num_steps / episode length``).
    """

    def __init__(self, env: Environment, num_envs: int, levels: LevelSet = LevelSet(), pool_size: int = 0):
        super().__init__(env, num_envs, levels)
        if pool_size < 1:
            raise ValueError(f"pool_size must be >= 1, got {pool_size}")
        self.pool_size = pool_size

    def new_pool(self, key, params=None) -> LevelPool:
        obs, state = self._fresh(key, self.pool_size, params)
        return LevelPool(obs, state, jnp.int32(0))

    def step_pool(self, key, state, action, params, pool: LevelPool):
        obs, state_st, reward, term, trunc, info = super().step(key, state, action, params)
        done = jnp.logical_or(term, trunc)
        new_obs, new_state = _hand_out(done, pool.used, (pool.obs, pool.state), obs, state_st)
        pool = pool.replace(used=pool.used + done.sum(dtype=jnp.int32))
        return (new_obs, new_state, reward, term, trunc, _final(info, obs, state_st)), pool

    def step(self, key, state, action, params=None):
        raise TypeError("PooledVecEnv hands out levels from a pool: call new_pool() and step_pool()")


def _hand_out(done: jax.Array, start: jax.Array, fresh: tuple[Any, Any], obs: Any, state: Any) -> tuple[Any, Any]:
    """Give the j-th finished env (in env order) fresh level ``start + j`` (mod the batch size)."""
    n_fresh = jax.tree_util.tree_leaves(fresh[0])[0].shape[0]
    slot = (start + jnp.cumsum(done) - 1) % n_fresh
    obs_re, state_re = jax.tree_util.tree_map(lambda x: x[slot], fresh)
    sel = lambda a, b: jax.vmap(_select)(done, a, b)
    return sel(obs_re, obs), sel(state_re, state)


def _final(info: dict, obs: Any, state: Any) -> dict:
    """``info`` with the finished episode's last observation and state (see :class:`AutoReset`)."""
    info = dict(info)
    info["final_obs"] = obs
    info["final_state"] = state
    return info


def vec_env(env: Environment, num_envs: int, levels: LevelSet = LevelSet(), reset_ratio: int = 1,
            level_pool: int = 0) -> VecEnv:
    """The auto-resetting vec env of the config options ``reset_ratio`` and ``level_pool`` (levels
    generated per env and rollout) over ``EpisodeStats(env)``."""
    stats = EpisodeStats(env)
    if level_pool > 0:
        return PooledVecEnv(stats, num_envs, levels, level_pool * num_envs)
    if reset_ratio > 1:
        return OptimisticVecEnv(stats, num_envs, levels, reset_ratio)
    return VecEnv(AutoReset(stats, levels), num_envs)
