"""Maze: Procgen Maze's rules in pure JAX.

Each level seed gives a randomised-Kruskal maze of odd size ``3..15`` (easy) or ``3..25`` (hard),
centred in a 15x15 / 25x25 world of wall; the whole world is scaled into the 64x64 observation.
The agent (a mouse) starts in the maze's bottom-left cell and the cheese sits in a uniformly
random other free cell. One cell per step; of Procgen's 15 actions, diagonals move horizontally,
4 and 9..14 do nothing. Reaching the cheese gives 10 and ends the episode; the timeout is 500
steps (a truncation). The level's theme (background, palette) is drawn from its seed
independently of the layout.

``distribution_mode="memory"`` is Procgen's memory mode: mazes of size 3..31 in a 31x31 world,
seen through an agent-centred window of 8x8 cells (8 px each), so the maze is partially observed.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl_gen.envs.procgen import mazegen
from jaxrl_gen.envs.procgen import themes as th
from jaxrl_gen.envs.procgen.base import OBS_SIZE, ProcgenGame, ProcgenParams, ProcgenState, check_mode, grid_move, maze_tiles
from jaxrl_gen.envs.procgen.render import TileRenderer

WORLD_DIM = {"easy": 15, "hard": 25, "memory": 31}
MEMORY_VIEW = 8  # cells across the agent-centred view in memory mode
REWARD = 10.0


@struct.dataclass
class MazeState(ProcgenState):
    free: jax.Array  # (world, world) bool, True where the agent may stand
    goal: jax.Array  # (2,) int32 cell of the cheese


class Maze(ProcgenGame):
    """Procgen Maze. ``distribution_mode`` ("easy"/"hard"/"memory") fixes the world size (a shape)."""

    name = "maze"

    def __init__(self, distribution_mode: str = "easy"):
        check_mode(distribution_mode, tuple(WORLD_DIM))
        self.distribution_mode = distribution_mode
        self.world = WORLD_DIM[distribution_mode]
        self.nodes = (self.world + 1) // 2
        self.renderer = TileRenderer(th.build_atlas(th.mouse, th.cheese), self.world, self.world)

    def generate(self, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Layout of a level: (free cells, agent start, cheese cell)."""
        k_size, k_maze, k_goal = jax.random.split(key, 3)
        k = jax.random.randint(k_size, (), 0, (self.world - 1) // 2) + 2  # maze_dim = 2k - 1
        n = 2 * k - 1
        margin = (self.world - n) // 2
        cells = mazegen.kruskal_maze(k_maze, k, k, self.nodes, self.nodes)
        free = mazegen.place(cells, margin, margin, (self.world, self.world))
        start = jnp.stack([margin + n - 1, margin]).astype(jnp.int32)
        not_start = jnp.ones_like(free).at[start[0], start[1]].set(False)
        goal = mazegen.random_cell(k_goal, free & not_start)
        return free, start, goal

    def reset_level(self, level: jax.Array, params: ProcgenParams) -> tuple[jax.Array, MazeState]:
        k_layout, theme = self.level_keys(level, params)
        free, start, goal = self.generate(k_layout)
        state = MazeState(
            time=jnp.zeros((), jnp.int32), level=level, pos=start, facing=jnp.int32(0), theme=theme,
            free=free, goal=goal,
        )
        return self.observe(state), state

    def step_env(self, key, state: MazeState, action, params):
        dr, dc = grid_move(action)
        target = state.pos + jnp.stack([dr, dc])
        inside = jnp.all((target >= 0) & (target < self.world))
        t = jnp.clip(target, 0, self.world - 1)
        ok = inside & state.free[t[0], t[1]]
        pos = jnp.where(ok, t, state.pos)
        done = jnp.all(pos == state.goal)
        state = state.replace(pos=pos, facing=self.facing(state.facing, dc))
        reward = jnp.where(done, REWARD, 0.0)
        return self.observe(state), state, reward, done, {}

    def tiles(self, state: MazeState) -> jax.Array:
        """Tile ids of the world: walls, floor, cheese and the agent on top."""
        return maze_tiles(state.free, state.goal, state.pos, state.facing)

    def render(self, state: MazeState, theme: th.Theme | None = None, size: int = OBS_SIZE) -> jax.Array:
        theme = state.theme if theme is None else theme
        if self.distribution_mode == "memory":
            return self.renderer.scrolled(self.tiles(state), state.pos, theme, MEMORY_VIEW, size)
        return self.renderer.full_view(self.tiles(state), theme, size)
