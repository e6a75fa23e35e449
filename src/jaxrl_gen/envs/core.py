"""The environment protocol (gymnax >= 1.0 style).

``reset(key, params) -> (obs, state)`` and
``step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)``.

*Static* settings that fix shapes (grid size, number of objects, view size) are constructor
arguments of the :class:`Environment` object and are hashable, so the object can be closed over
by ``jax.jit``. Everything that varies per instance (level seed, dynamics, colours, max steps) lives
in a traced ``EnvParams`` pytree, so one compile serves every instance and ``params`` can be vmapped.

Every environment state carries ``time`` (steps since reset) and ``level`` (the level seed it was
generated from), so wrappers can implement truncation, episode statistics and level sampling once.
"""

from __future__ import annotations

from typing import Any, Generic, TypeVar

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_gen.envs.spaces import Box, Discrete


@struct.dataclass
class EnvParams:
    """Traced per-instance parameters shared by every environment."""

    max_steps: int = 100


@struct.dataclass
class EnvState:
    """Fields every environment state has; concrete envs subclass and add theirs."""

    time: jax.Array
    level: jax.Array


S = TypeVar("S", bound=EnvState)
P = TypeVar("P", bound=EnvParams)


class Environment(Generic[S, P]):
    """Base class. Subclasses implement ``reset_level`` and ``step_env``.

    ``reset(key, params)`` draws a level seed from ``key`` (the full distribution) unless a
    wrapper supplies one via ``reset_to_level``; ``step`` handles time and truncation.
    """

    name: str = "env"

    @property
    def default_params(self) -> P:  # pragma: no cover - overridden
        return EnvParams()  # type: ignore[return-value]

    # --- to implement -------------------------------------------------------------------
    def reset_level(self, level: jax.Array, params: P) -> tuple[jax.Array, S]:
        """Build the initial state of level ``level`` (an int32 seed): a pure function of it."""
        raise NotImplementedError

    def step_env(
        self, key: jax.Array, state: S, action: jax.Array, params: P
    ) -> tuple[jax.Array, S, jax.Array, jax.Array, dict[str, Any]]:
        """One transition: ``(obs, state, reward, terminated, info)``.

        ``state.time`` already counts this step; truncation at ``params.max_steps`` is added by
        :meth:`step`. ``info["success"]`` may be set; it defaults to ``terminated & (reward > 0)``.
        """
        raise NotImplementedError

    def observation_space(self, params: P) -> Box | Discrete:
        raise NotImplementedError

    def action_space(self, params: P) -> Box | Discrete:
        raise NotImplementedError

    # --- the protocol -------------------------------------------------------------------
    def reset(self, key: jax.Array, params: P | None = None) -> tuple[jax.Array, S]:
        params = self.default_params if params is None else params
        level = jax.random.randint(key, (), 0, jnp.iinfo(jnp.int32).max, dtype=jnp.int32)
        return self.reset_to_level(level, params)

    def reset_to_level(self, level: jax.Array, params: P | None = None) -> tuple[jax.Array, S]:
        params = self.default_params if params is None else params
        return self.reset_level(jnp.asarray(level, jnp.int32), params)

    def step(
        self, key: jax.Array, state: S, action: jax.Array, params: P | None = None
    ) -> tuple[jax.Array, S, jax.Array, jax.Array, jax.Array, dict[str, Any]]:
        params = self.default_params if params is None else params
        # time counts the step being taken (MiniGrid increments step_count before the action)
        state = state.replace(time=state.time + 1)
        obs, state, reward, terminated, info = self.step_env(key, state, action, params)
        truncated = jnp.logical_and(state.time >= params.max_steps, jnp.logical_not(terminated))
        info = dict(info)
        info.setdefault("success", jnp.asarray(terminated, jnp.bool_) & (reward > 0))
        return obs, state, jnp.asarray(reward, jnp.float32), jnp.asarray(terminated, jnp.bool_), truncated, info

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name})"
