"""LongMaze: a partially observed scrolling game whose level length varies with the seed.

A randomised-Kruskal maze ``rows`` nodes high and a seed-dependent number of nodes long (easy:
3 x 4..24 nodes, i.e. 5 x 7..47 cells; hard: 4 x 4..40) with a fraction ``open_prob`` of its
remaining walls knocked out so that many routes lead right. The agent starts in the leftmost
column, the goal flag sits in the rightmost one. The observation is an agent-centred window of
8 x 8 cells (8 px each, as Procgen's memory mode), so the goal is out of sight for most of a level
and the first frames of a short and of a long level look alike: the value of a first frame depends
on the unseen length while the best first moves do not (the policy-value asymmetry of IDAAC,
thesis ch. 4). The background pans at half the camera speed, so frames of one level differ in
their background.

Reaching the flag gives 10 and ends the episode; the timeout is 500 steps; actions as in Maze.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_gen.envs.procgen import mazegen
from jaxrl_gen.envs.procgen import themes as th
from jaxrl_gen.envs.procgen.base import OBS_SIZE, ProcgenGame, ProcgenParams, ProcgenState, check_mode, grid_move, maze_tiles
from jaxrl_gen.envs.procgen.render import TileRenderer

SHAPES = {"easy": (3, 24), "hard": (4, 40)}  # node rows, most node columns
MIN_COLS = 4
VIEW = 8
REWARD = 10.0


@struct.dataclass
class LongMazeParams(ProcgenParams):
    open_prob: float = 0.25  # chance that a wall left by Kruskal is removed (more routes)


@struct.dataclass
class LongMazeState(ProcgenState):
    free: jax.Array  # (2 rows + 1, 2 cols + 1) bool
    goal: jax.Array  # (2,) int32
    length: jax.Array  # int32, nodes along the level (its length)


class LongMaze(ProcgenGame):
    """The scrolling game. ``distribution_mode`` fixes the height and the maximum length."""

    name = "longmaze"

    def __init__(self, distribution_mode: str = "easy"):
        check_mode(distribution_mode)
        self.distribution_mode = distribution_mode
        self.node_rows, self.node_cols = SHAPES[distribution_mode]
        self.shape = (2 * self.node_rows + 1, 2 * self.node_cols + 1)
        self.renderer = TileRenderer(th.build_atlas(th.explorer, th.flag), *self.shape)

    @property
    def default_params(self) -> LongMazeParams:
        return LongMazeParams()

    def generate(self, key: jax.Array, open_prob: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        """Layout: (free cells, agent start, goal cell, length in nodes)."""
        kl, km, ko, ks, kg = jax.random.split(key, 5)
        rows, cols = self.node_rows, self.node_cols
        length = jax.random.randint(kl, (), MIN_COLS, cols + 1)
        carved = mazegen.spanning_tree(mazegen.wall_order(km, rows, cols), rows, length, rows, cols)
        extra = jax.random.uniform(ko, carved.shape) < open_prob
        carved = carved | (extra & mazegen.active_walls(rows, length, rows, cols))
        cells = mazegen.maze_cells(carved, rows, length, rows, cols)
        free = mazegen.place(cells, 1, 1, self.shape)
        r0, r1 = jax.random.randint(ks, (), 0, rows), jax.random.randint(kg, (), 0, rows)
        start = jnp.stack([1 + 2 * r0, 1]).astype(jnp.int32)
        goal = jnp.stack([1 + 2 * r1, 2 * length - 1]).astype(jnp.int32)
        return free, start, goal, length.astype(jnp.int32)

    def reset_level(self, level: jax.Array, params: LongMazeParams) -> tuple[jax.Array, LongMazeState]:
        k_layout, theme = self.level_keys(level, params)
        free, start, goal, length = self.generate(k_layout, params.open_prob)
        state = LongMazeState(
            time=jnp.zeros((), jnp.int32), level=level, pos=start, facing=jnp.int32(1), theme=theme,
            free=free, goal=goal, length=length,
        )
        return self.observe(state), state

    def step_env(self, key, state: LongMazeState, action, params):
        dr, dc = grid_move(action)
        t = state.pos + jnp.stack([dr, dc])
        ok = state.free[t[0], t[1]]  # the wall border keeps t inside
        pos = jnp.where(ok, t, state.pos)
        done = jnp.all(pos == state.goal)
        state = state.replace(pos=pos, facing=self.facing(state.facing, dc))
        return self.observe(state), state, jnp.where(done, REWARD, 0.0), done, {}

    def tiles(self, state: LongMazeState) -> jax.Array:
        return maze_tiles(state.free, state.goal, state.pos, state.facing)

    def render(self, state: LongMazeState, theme: th.Theme | None = None, size: int = OBS_SIZE) -> jax.Array:
        theme = state.theme if theme is None else theme
        return self.renderer.scrolled(self.tiles(state), state.pos, theme, VIEW, size)

    def render_level(self, state: LongMazeState, theme: th.Theme | None = None, cell_px: int = 4) -> jax.Array:
        """The whole level (not the agent's view) at ``cell_px`` pixels per cell, for people."""
        theme = state.theme if theme is None else theme
        rows, cols = self.shape
        return self.renderer.full_view(self.tiles(state), theme, rows * cell_px, cols * cell_px)
