"""What the Procgen-style games share: parameters, the 15-action interface, spaces, rendering."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_gen.envs.core import EnvParams, EnvState, Environment
from jaxrl_gen.envs.procgen import themes as th
from jaxrl_gen.envs.procgen.themes import Theme, sample_theme
from jaxrl_gen.envs.spaces import Box, Discrete

#: Procgen's button combos (``procgen/env.py::get_combos``), in action order.
ACTION_NAMES = (
    "LEFT+DOWN", "LEFT", "LEFT+UP", "DOWN", "NOOP", "UP", "RIGHT+DOWN", "RIGHT", "RIGHT+UP",
    "D", "A", "W", "S", "Q", "E",
)
NUM_ACTIONS = 15
OBS_SIZE = 64
DISTRIBUTION_MODES = ("easy", "hard")


@struct.dataclass
class ProcgenParams(EnvParams):
    """Traced parameters of every Procgen-style game.

    ``max_steps`` is Procgen's timeout (a truncation here). ``use_backgrounds=False`` draws black
    backgrounds and ``restrict_themes=True`` uses palette 0 only, as Procgen's options of the
    same names.
    """

    max_steps: int = 500
    use_backgrounds: bool = True
    restrict_themes: bool = False


@struct.dataclass
class ProcgenState(EnvState):
    """Fields every game has: agent cell ``pos`` (row, col), sprite ``facing`` (0 left, 1 right)
    and the level's ``theme``."""

    pos: jax.Array
    facing: jax.Array
    theme: Theme


def grid_move(action: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(row, col) displacement of an action under Procgen Maze's rule.

    ``move = action % 9`` for actions 0..8 (``vx = move // 3 - 1``, ``vy = move % 3 - 1`` with y
    pointing up) and 9..14 do nothing; a horizontal component cancels the vertical one, so
    diagonals move horizontally.
    """
    move = jnp.where(action < 9, action, 4)
    vx = move // 3 - 1
    vy = jnp.where(vx != 0, 0, move % 3 - 1)
    return (-vy).astype(jnp.int32), vx.astype(jnp.int32)


def maze_tiles(free: jax.Array, goal: jax.Array, pos: jax.Array, facing: jax.Array) -> jax.Array:
    """Tile ids of a maze world: walls, floor, the goal and the agent (facing left/right) on top."""
    t = jnp.where(free, th.FLOOR, th.WALL).astype(jnp.int8)
    t = t.at[goal[0], goal[1]].set(th.GOAL)
    return t.at[pos[0], pos[1]].set((th.AGENT_L + facing).astype(jnp.int8))


def check_mode(distribution_mode: str, valid: tuple[str, ...] = DISTRIBUTION_MODES) -> None:
    if distribution_mode not in valid:
        raise ValueError(f"unknown distribution_mode {distribution_mode!r}; valid: {', '.join(valid)}")


class ProcgenGame(Environment):
    """Base of the pixel games: 64x64x3 uint8 observations, Procgen's 15 actions.

    Subclasses implement ``reset_level``, ``step_env`` and ``render(state, theme, size)``.
    """

    @property
    def default_params(self) -> ProcgenParams:
        return ProcgenParams()

    def observation_space(self, params: ProcgenParams) -> Box:
        return Box(0, 255, (OBS_SIZE, OBS_SIZE, 3), jnp.uint8)

    def action_space(self, params: ProcgenParams) -> Discrete:
        return Discrete(NUM_ACTIONS)

    def level_keys(self, level: jax.Array, params: ProcgenParams) -> tuple[jax.Array, Theme]:
        """The layout key and the theme of a level: both pure functions of the seed, independent
        of each other."""
        k_layout, k_theme = jax.random.split(jax.random.PRNGKey(level))
        return k_layout, sample_theme(k_theme, params.use_backgrounds, params.restrict_themes)

    def render(self, state: ProcgenState, theme: Theme | None = None, size: int = OBS_SIZE) -> jax.Array:
        """The state drawn under ``theme`` (default: its own), ``size x size x 3`` uint8."""
        raise NotImplementedError

    def observe(self, state: ProcgenState) -> jax.Array:
        return self.render(state, state.theme, OBS_SIZE)

    @staticmethod
    def facing(old: jax.Array, dcol: jax.Array) -> jax.Array:
        """Sprites face the last horizontal move (Procgen mirrors them when moving right)."""
        return jnp.where(dcol > 0, 1, jnp.where(dcol < 0, 0, old)).astype(jnp.int32)
