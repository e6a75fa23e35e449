"""GridNav: the tiny built-in task used by the default run and the tests.

An ``size x size`` room; each level seed fixes the agent's start cell and the goal cell (never the
same). Observation: one-hot agent cell and one-hot goal cell, concatenated (float32, 2*size^2).
Actions: 0 right, 1 down, 2 left, 3 up (moves into the border are no-ops). Reaching the goal ends
the episode with MiniGrid's reward ``1 - 0.9 * t / max_steps``; the episode truncates at
``max_steps``. PPO learns it on 2 CPU cores in seconds; with few training levels it over-fits them,
which makes the train/test gap visible.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_gen.envs.core import EnvParams, EnvState, Environment
from jaxrl_gen.envs.spaces import Box, Discrete

_MOVES = jnp.array([[1, 0], [0, 1], [-1, 0], [0, -1]], jnp.int32)


@struct.dataclass
class GridNavParams(EnvParams):
    max_steps: int = 24


@struct.dataclass
class GridNavState(EnvState):
    pos: jax.Array
    goal: jax.Array


class GridNav(Environment):
    name = "gridnav"

    def __init__(self, size: int = 5):
        if size < 2:
            raise ValueError(f"GridNav size must be >= 2, got {size}")
        self.size = size

    @property
    def default_params(self) -> GridNavParams:
        return GridNavParams(max_steps=4 * self.size)

    def _obs(self, pos: jax.Array, goal: jax.Array) -> jax.Array:
        n = self.size * self.size
        a = jax.nn.one_hot(pos[1] * self.size + pos[0], n)
        g = jax.nn.one_hot(goal[1] * self.size + goal[0], n)
        return jnp.concatenate([a, g]).astype(jnp.float32)

    def reset_level(self, level, params):
        k1, k2 = jax.random.split(jax.random.PRNGKey(level))
        n = self.size * self.size
        start = jax.random.randint(k1, (), 0, n)
        other = jax.random.randint(k2, (), 0, n - 1)
        other = other + (other >= start)  # uniform over the cells other than the start
        to_xy = lambda c: jnp.stack([c % self.size, c // self.size]).astype(jnp.int32)
        pos, goal = to_xy(start), to_xy(other)
        state = GridNavState(time=jnp.zeros((), jnp.int32), level=level, pos=pos, goal=goal)
        return self._obs(pos, goal), state

    def step_env(self, key, state, action, params):
        pos = jnp.clip(state.pos + _MOVES[action], 0, self.size - 1)
        at_goal = jnp.all(pos == state.goal)
        reward = jnp.where(at_goal, 1.0 - 0.9 * state.time / params.max_steps, 0.0)
        state = state.replace(pos=pos)
        return self._obs(pos, state.goal), state, reward, at_goal, {}

    def observation_space(self, params):
        return Box(0.0, 1.0, (2 * self.size * self.size,), jnp.float32)

    def action_space(self, params):
        return Discrete(4)


@struct.dataclass
class PointMassParams(EnvParams):
    max_steps: int = 50
    speed: float = 0.1
    goal_radius: float = 0.1


@struct.dataclass
class PointMassState(EnvState):
    pos: jax.Array
    goal: jax.Array


class PointMass(Environment):
    """A continuous-control point mass in ``[-1, 1]^2`` that must reach a per-level goal.

    Action: a velocity in ``[-1, 1]^2`` (clipped), scaled by ``speed``. Reward: ``-0.1 * distance``
    per step plus 1 on reaching the goal (terminal). Observation: position and goal (4 floats).
    """

    name = "pointmass"

    @property
    def default_params(self) -> PointMassParams:
        return PointMassParams()

    def reset_level(self, level, params):
        k1, k2 = jax.random.split(jax.random.PRNGKey(level))
        pos = jax.random.uniform(k1, (2,), minval=-0.8, maxval=0.8)
        goal = jax.random.uniform(k2, (2,), minval=-0.8, maxval=0.8)
        state = PointMassState(time=jnp.zeros((), jnp.int32), level=level, pos=pos, goal=goal)
        return jnp.concatenate([pos, goal]), state

    def step_env(self, key, state, action, params):
        pos = jnp.clip(state.pos + params.speed * jnp.clip(action, -1.0, 1.0), -1.0, 1.0)
        dist = jnp.linalg.norm(pos - state.goal)
        reached = dist < params.goal_radius
        reward = -0.1 * dist + reached.astype(jnp.float32)
        state = state.replace(pos=pos)
        return jnp.concatenate([pos, state.goal]), state, reward, reached, {"success": reached}

    def observation_space(self, params):
        return Box(-1.0, 1.0, (4,), jnp.float32)

    def action_space(self, params):
        return Box(-1.0, 1.0, (2,), jnp.float32)
