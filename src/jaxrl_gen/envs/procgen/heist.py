"""Heist: Procgen Heist's level generator and rules on a grid, in pure JAX.

As ``heist.cpp`` / ``MazeGen::generate_maze_with_doors``: world 9x9 (easy) or 13x13 (hard);
``difficulty ~ U{0..(world-5)/2}``, maze size ``2 difficulty + 5`` at a random offset,
``num_keys = min(difficulty + U{0,1}, 3)``. Locks are put on random forks (cells with more than
two free neighbours); the agent starts on a random free cell next to no lock. Then, starting from
the agent's region: the nearest unassigned lock gets the next colour, its key goes to a random
cell of the region reachable so far (new cells only), the lock is opened and the region grows
through it; after the last lock the gem goes to a random cell of the newest region. So the keys
must be collected in order (blue, green, red) and the gem lies behind every lock.

A key is picked up by walking onto it; a lock is passable (and vanishes) once its key is held.
Reaching the gem gives 10 and ends the episode; the timeout is 1000 steps. Held keys are drawn in
the top-right corner, as in Procgen.

Differences from Procgen: the agent moves one cell per step (Procgen Heist moves continuously at
speed 0.75 cells per step) with Maze's action rule; ties between equally near locks go to the
lowest cell index.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxrl_gen.envs.procgen import mazegen
from jaxrl_gen.envs.procgen import themes as th
from jaxrl_gen.envs.procgen.base import OBS_SIZE, ProcgenGame, ProcgenParams, ProcgenState, check_mode, grid_move
from jaxrl_gen.envs.procgen.render import TileRenderer, resize_sprite, stamp

WORLD_DIM = {"easy": 9, "hard": 13}
MIN_MAZE_DIM = 5
MAX_KEYS = 3
REWARD = 10.0
_BIG = 1 << 20


@struct.dataclass
class HeistParams(ProcgenParams):
    max_steps: int = 1000


@struct.dataclass
class HeistState(ProcgenState):
    tiles: jax.Array  # (world, world) int8 tile ids: floor, wall, keys, locks, gem
    has_keys: jax.Array  # (3,) bool
    num_keys: jax.Array  # int32, keys (= locks) in this level


def _flood(start: jax.Array, passable: jax.Array) -> jax.Array:
    """BFS distance from the cells of ``start`` through ``passable`` cells (``_BIG`` if unreached)."""

    def cond(c):
        return jnp.any(c[1])

    def body(c):
        dist, frontier, d = c
        new = mazegen.dilate(frontier) & passable & (dist == _BIG)
        return jnp.where(new, d + 1, dist), new, d + 1

    dist0 = jnp.where(start, 0, _BIG)
    dist, _, _ = jax.lax.while_loop(cond, body, (dist0, start, jnp.int32(0)))
    return dist


def _neighbour_min(x: jax.Array) -> jax.Array:
    p = jnp.pad(x, 1, constant_values=_BIG)
    return jnp.minimum(jnp.minimum(p[:-2, 1:-1], p[2:, 1:-1]), jnp.minimum(p[1:-1, :-2], p[1:-1, 2:]))


class Heist(ProcgenGame):
    """Procgen Heist on a grid. ``distribution_mode`` fixes the world size."""

    name = "heist"

    def __init__(self, distribution_mode: str = "easy"):
        check_mode(distribution_mode)
        self.distribution_mode = distribution_mode
        self.world = WORLD_DIM[distribution_mode]
        self.nodes = (self.world + 1) // 2
        atlas = th.build_atlas(th.astronaut, th.gem)
        self.renderer = TileRenderer(atlas, self.world, self.world)
        self._hud: dict[int, list[tuple[np.ndarray, int, int]]] = {}

    @property
    def default_params(self) -> HeistParams:
        return HeistParams()

    def generate(self, key: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
        """Layout of a level: (tile ids, agent start, number of keys)."""
        w = self.world
        ks = jax.random.split(key, 8)
        max_diff = (w - MIN_MAZE_DIM) // 2
        difficulty = jax.random.randint(ks[0], (), 0, max_diff + 1)
        num_keys = jnp.minimum(difficulty + jax.random.randint(ks[1], (), 0, 2), MAX_KEYS)
        n = 2 * difficulty + MIN_MAZE_DIM
        k = difficulty + (MIN_MAZE_DIM + 1) // 2
        cells = mazegen.kruskal_maze(ks[2], k, k, self.nodes, self.nodes)
        off_x = jax.random.randint(ks[3], (), 0, w - n + 1)
        off_y = jax.random.randint(ks[4], (), 0, w - n + 1)
        free = mazegen.place(cells, off_y, off_x, (w, w))

        # locks on random forks (as many as there are forks, at most num_keys)
        forks = free & (mazegen.neighbour_count(free) > 2)
        score = jnp.where(forks, jax.random.uniform(ks[5], (w, w)), -1.0).ravel()
        top, top_idx = jax.lax.top_k(score, MAX_KEYS)
        chosen = (top >= 0) & (jnp.arange(MAX_KEYS) < num_keys)
        num_locks = jnp.sum(chosen).astype(jnp.int32)
        doors = jnp.zeros(w * w, jnp.bool_).at[jnp.where(chosen, top_idx, w * w)].set(True, mode="drop")
        doors = doors.reshape(w, w)
        start = mazegen.random_cell(ks[6], free & ~mazegen.dilate(doors))

        item_keys = jax.random.split(ks[7], MAX_KEYS + 1)
        flat = jnp.arange(w * w).reshape(w, w)

        def phase(j, carry):
            tiles, reached, closed = carry
            active = j <= num_locks
            dist = _flood(reached, free & ~closed)
            seen = dist < _BIG
            # the nearest closed lock gets colour j (lowest cell index on ties)
            lock_d = jnp.where(closed, _neighbour_min(dist), _BIG)
            nearest = closed & (lock_d == jnp.min(lock_d))
            lock = nearest & (flat == jnp.min(jnp.where(nearest, flat, w * w))) & (j < num_locks)
            # key j (or the gem after the last lock) on a random newly reachable cell
            spot = mazegen.random_cell(item_keys[j], seen & ~reached)
            item = jnp.where(j < num_locks, th.KEY0 + j, th.GOAL)
            tiles = jnp.where(active, tiles.at[spot[0], spot[1]].set(item), tiles)
            tiles = jnp.where(lock, th.LOCK0 + j, tiles)
            reached = jnp.where(active, seen | lock, reached)
            return tiles, reached, closed & ~lock

        tiles = jnp.where(free, th.FLOOR, th.WALL).astype(jnp.int32)
        reached = jnp.zeros((w, w), jnp.bool_).at[start[0], start[1]].set(True)
        tiles, _, _ = jax.lax.fori_loop(0, MAX_KEYS + 1, phase, (tiles, reached, doors))
        return tiles.astype(jnp.int8), start, num_locks

    def reset_level(self, level: jax.Array, params: HeistParams) -> tuple[jax.Array, HeistState]:
        k_layout, theme = self.level_keys(level, params)
        tiles, start, num_keys = self.generate(k_layout)
        state = HeistState(
            time=jnp.zeros((), jnp.int32), level=level, pos=start, facing=jnp.int32(0), theme=theme,
            tiles=tiles, has_keys=jnp.zeros(MAX_KEYS, jnp.bool_), num_keys=num_keys,
        )
        return self.observe(state), state

    def step_env(self, key, state: HeistState, action, params):
        dr, dc = grid_move(action)
        target = state.pos + jnp.stack([dr, dc])
        inside = jnp.all((target >= 0) & (target < self.world))
        t = jnp.clip(target, 0, self.world - 1)
        tile = state.tiles[t[0], t[1]].astype(jnp.int32)
        is_lock = (tile >= th.LOCK0) & (tile < th.LOCK0 + MAX_KEYS)
        lock_open = state.has_keys[jnp.clip(tile - th.LOCK0, 0, MAX_KEYS - 1)]
        ok = inside & (tile != th.WALL) & (~is_lock | lock_open)
        pos = jnp.where(ok, t, state.pos)
        here = state.tiles[pos[0], pos[1]].astype(jnp.int32)
        is_key = (here >= th.KEY0) & (here < th.KEY0 + MAX_KEYS)
        has_keys = state.has_keys | (is_key & (jnp.arange(MAX_KEYS) == here - th.KEY0))
        # picked-up keys and opened locks disappear
        consumed = is_key | ((here >= th.LOCK0) & (here < th.LOCK0 + MAX_KEYS))
        tiles = state.tiles.at[pos[0], pos[1]].set(jnp.where(consumed, th.FLOOR, here).astype(jnp.int8))
        done = here == th.GOAL
        state = state.replace(pos=pos, facing=self.facing(state.facing, dc), tiles=tiles, has_keys=has_keys)
        return self.observe(state), state, jnp.where(done, REWARD, 0.0), done, {}

    def _hud_sprites(self, size: int) -> list[tuple[np.ndarray, int, int]]:
        """Ring keys (top-right, rightmost first), scaled to ``size``."""
        if size not in self._hud:
            px = max(4, 6 * size // 64)
            atlas = np.asarray(self.renderer.atlas).reshape(th.NUM_PALETTES, -1, th.SPRITE, th.SPRITE, 4)
            self._hud[size] = [
                (resize_sprite(atlas[0, th.KEY0 + i], px), size // 64, size - (i + 1) * px - size // 64)
                for i in range(MAX_KEYS)
            ]
        return self._hud[size]

    def render(self, state: HeistState, theme: th.Theme | None = None, size: int = OBS_SIZE) -> jax.Array:
        theme = state.theme if theme is None else theme
        tiles = state.tiles.at[state.pos[0], state.pos[1]].set((th.AGENT_L + state.facing).astype(jnp.int8))
        img = self.renderer.full_view(tiles, theme, size)
        for i, (sprite, top, left) in enumerate(self._hud_sprites(size)):
            img = stamp(img, sprite, top, left, state.has_keys[i])
        return img
