"""Procgen-style pixel games in pure JAX: 64x64x3 uint8 observations, Procgen's 15 actions, levels
as pure functions of their seed, and visual themes that can be swapped on any state.

* :class:`Maze` - Procgen Maze's rules;
* :class:`Heist` - keys and coloured locks collected in order before the gem;
* :class:`LongMaze` - a partially observed scrolling maze whose length varies per level.
"""

from jaxrl_gen.envs.procgen.base import ACTION_NAMES, NUM_ACTIONS, ProcgenGame, ProcgenParams, ProcgenState
from jaxrl_gen.envs.procgen.heist import Heist, HeistParams, HeistState
from jaxrl_gen.envs.procgen.longmaze import LongMaze, LongMazeParams, LongMazeState
from jaxrl_gen.envs.procgen.maze import Maze, MazeState
from jaxrl_gen.envs.procgen.themes import NUM_BACKGROUNDS, NUM_PALETTES, Theme, make_theme

__all__ = [
    "ACTION_NAMES", "NUM_ACTIONS", "NUM_BACKGROUNDS", "NUM_PALETTES", "Heist", "HeistParams", "HeistState",
    "LongMaze", "LongMazeParams", "LongMazeState", "Maze", "MazeState", "ProcgenGame", "ProcgenParams",
    "ProcgenState", "Theme", "make_theme",
]
