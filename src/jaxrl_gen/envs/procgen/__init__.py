"""Procgen-style pixel games in pure JAX: 64x64x3 uint8 observations, Procgen's 15 actions, levels
as pure functions of their seed, and visual themes that can be swapped on any state.

* :class:`Maze` - Procgen Maze's rules (presets ``maze``, ``maze-hard``);
* :class:`Heist` - keys and coloured locks collected in order before the gem (``heist``, ``heist-hard``);
* :class:`LongMaze` - a partially observed scrolling maze whose length varies per level
  (``longmaze``, ``longmaze-hard``).

Usage::

    from jaxrl_gen.envs import registry
    from jaxrl_gen.envs.procgen import make_theme, other_backgrounds

    env, params = registry.make("maze")             # train levels [0, 200), test: full distribution
    obs, state = env.reset_to_level(7, params)      # a level is a pure function of its seed
    img = env.render(state, make_theme(3, 5))       # the same state under another theme
    big = env.render(state, size=256)               # a larger resolution for videos
    variants = jax.vmap(env.render, (None, 0))(state, other_backgrounds(state.theme, key, 10))

``export`` records episodes and writes PNGs, PNG strips and GIFs; ``solver`` solves levels by BFS.
"""

from jaxrl_gen.envs.procgen.base import ACTION_NAMES, NUM_ACTIONS, ProcgenGame, ProcgenParams, ProcgenState
from jaxrl_gen.envs.procgen.heist import Heist, HeistParams, HeistState
from jaxrl_gen.envs.procgen.longmaze import LongMaze, LongMazeParams, LongMazeState
from jaxrl_gen.envs.procgen.maze import Maze, MazeState
from jaxrl_gen.envs.procgen.themes import NUM_BACKGROUNDS, NUM_PALETTES, Theme, make_theme, other_backgrounds

__all__ = [
    "ACTION_NAMES", "NUM_ACTIONS", "NUM_BACKGROUNDS", "NUM_PALETTES", "Heist", "HeistParams", "HeistState",
    "LongMaze", "LongMazeParams", "LongMazeState", "Maze", "MazeState", "ProcgenGame", "ProcgenParams",
    "ProcgenState", "Theme", "make_theme", "other_backgrounds",
]
