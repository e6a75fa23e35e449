"""Wrappers written once for every environment: level sampling, episode statistics, auto-reset.

Typical stack (built by :func:`jaxrl_gen.envs.registry.make_vec`)::

    VecEnv(AutoReset(EpisodeStats(env), levels), num_envs)        # reset in the same step
    OptimisticVecEnv(EpisodeStats(env), levels, num_envs, ratio)  # expensive generators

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
        info = dict(info)
        info["final_obs"] = obs
        info["final_state"] = state_st
        return _select(done, obs_re, obs), _select(done, state_re, state_st), reward, term, trunc, info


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


class OptimisticVecEnv(VecEnv):
    """Batched auto-reset that generates only ``ceil(num_envs / reset_ratio)`` new levels per step
    and hands them to the envs that finished (as in Craftax's optimistic reset).

    When more envs finish in one step than levels were generated, some receive the same level
    (and the same initial state): the price of not paying a full reset per env per step.
    """

    def __init__(self, env: Environment, num_envs: int, levels: LevelSet = LevelSet(), reset_ratio: int = 16):
        super().__init__(env, num_envs)
        if reset_ratio < 1:
            raise ValueError(f"reset_ratio must be >= 1, got {reset_ratio}")
        self.levels = levels
        self.num_resets = max(1, -(-num_envs // reset_ratio))

    def reset(self, key, params=None):
        levels = self.levels.sample(key, (self.num_envs,))
        return jax.vmap(self.env.reset_to_level, in_axes=(0, None))(levels, params)

    def step(self, key, state, action, params=None):
        k_step, k_level = jax.random.split(key)
        keys = jax.random.split(k_step, self.num_envs)
        obs, state_st, reward, term, trunc, info = jax.vmap(self.env.step, in_axes=(0, 0, 0, None))(
            keys, state, action, params
        )
        done = jnp.logical_or(term, trunc)
        levels = self.levels.sample(k_level, (self.num_resets,))
        obs_re, state_re = jax.vmap(self.env.reset_to_level, in_axes=(0, None))(levels, params)
        # the j-th finished env takes generated reset j (mod num_resets)
        slot = (jnp.cumsum(done) - 1) % self.num_resets
        pick = lambda x: x[slot]
        obs_re, state_re = pick(obs_re), jax.tree_util.tree_map(pick, state_re)
        sel = lambda a, b: jax.vmap(_select)(done, a, b)
        info = dict(info)
        info["final_obs"] = obs
        info["final_state"] = state_st
        return sel(obs_re, obs), sel(state_re, state_st), reward, term, trunc, info
