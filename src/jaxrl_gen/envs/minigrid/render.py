"""RGB renders of MiniGrid states (full grid and agent view), with MiniGrid's tile geometry.

Tiles are drawn once per tile size in NumPy, supersampled 3x and averaged (as MiniGrid does), for
every (type, colour, state) x highlight x agent direction; a render is then a gather in JAX.
"""

from __future__ import annotations

from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.minigrid import engine as E

COLORS = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [112, 39, 195], [255, 255, 0], [100, 100, 100]], np.float64)
N_CODES = 11 * 18  # type * 18 + colour * 3 + state
SUBDIVS = 3


def code_index(code: jax.Array) -> jax.Array:
    return E.cell_type(code) * 18 + E.cell_color(code) * 3 + jnp.minimum(E.cell_state(code), 2)


def _rect(xs, ys, x0, x1, y0, y1):
    return (xs >= x0) & (xs <= x1) & (ys >= y0) & (ys <= y1)


def _circle(xs, ys, cx, cy, r):
    return (xs - cx) ** 2 + (ys - cy) ** 2 <= r * r


def _line(xs, ys, x0, y0, x1, y1, r):
    d = np.array([x1 - x0, y1 - y0])
    length = np.linalg.norm(d)
    d = d / length
    a = np.clip((xs - x0) * d[0] + (ys - y0) * d[1], 0, length)
    px, py = x0 + a * d[0], y0 + a * d[1]
    return np.hypot(xs - px, ys - py) <= r


def _triangle(xs, ys, a, b, c):
    a, b, c = (np.asarray(v, np.float64) for v in (a, b, c))
    v0, v1 = c - a, b - a
    v2x, v2y = xs - a[0], ys - a[1]
    d00, d01, d11 = v0 @ v0, v0 @ v1, v1 @ v1
    d02, d12 = v0[0] * v2x + v0[1] * v2y, v1[0] * v2x + v1[1] * v2y
    inv = 1 / (d00 * d11 - d01 * d01)
    u, v = (d11 * d02 - d01 * d12) * inv, (d00 * d12 - d01 * d02) * inv
    return (u >= 0) & (v >= 0) & (u + v < 1)


def _draw_object(img, xs, ys, t, c, s):
    col = COLORS[c]
    black = np.zeros(3)
    fill = lambda m, v: img.__setitem__(m, np.asarray(v).astype(np.uint8))
    if t == E.GOAL or t == E.WALL:
        fill(_rect(xs, ys, 0, 1, 0, 1), col)
    elif t == E.FLOOR:
        fill(_rect(xs, ys, 0.031, 1, 0.031, 1), col / 2)
    elif t == E.LAVA:
        fill(_rect(xs, ys, 0, 1, 0, 1), (255, 128, 0))
        for i in range(3):
            lo, hi = 0.3 + 0.2 * i, 0.4 + 0.2 * i
            for x0, y0, x1, y1 in ((0.1, lo, 0.3, hi), (0.3, hi, 0.5, lo), (0.5, lo, 0.7, hi), (0.7, hi, 0.9, lo)):
                fill(_line(xs, ys, x0, y0, x1, y1, 0.03), black)
    elif t == E.DOOR:
        if s == E.OPEN:
            fill(_rect(xs, ys, 0.88, 1.0, 0.0, 1.0), col)
            fill(_rect(xs, ys, 0.92, 0.96, 0.04, 0.96), black)
        elif s == E.LOCKED:
            fill(_rect(xs, ys, 0, 1, 0, 1), col)
            fill(_rect(xs, ys, 0.06, 0.94, 0.06, 0.94), 0.45 * col)
            fill(_rect(xs, ys, 0.52, 0.75, 0.50, 0.56), col)
        else:
            fill(_rect(xs, ys, 0, 1, 0, 1), col)
            fill(_rect(xs, ys, 0.04, 0.96, 0.04, 0.96), black)
            fill(_rect(xs, ys, 0.08, 0.92, 0.08, 0.92), col)
            fill(_rect(xs, ys, 0.12, 0.88, 0.12, 0.88), black)
            fill(_circle(xs, ys, 0.75, 0.50, 0.08), col)
    elif t == E.KEY:
        fill(_rect(xs, ys, 0.50, 0.63, 0.31, 0.88), col)
        fill(_rect(xs, ys, 0.38, 0.50, 0.59, 0.66), col)
        fill(_rect(xs, ys, 0.38, 0.50, 0.81, 0.88), col)
        fill(_circle(xs, ys, 0.56, 0.28, 0.190), col)
        fill(_circle(xs, ys, 0.56, 0.28, 0.064), black)
    elif t == E.BALL:
        fill(_circle(xs, ys, 0.5, 0.5, 0.31), col)
    elif t == E.BOX:
        fill(_rect(xs, ys, 0.12, 0.88, 0.12, 0.88), col)
        fill(_rect(xs, ys, 0.18, 0.82, 0.18, 0.82), black)
        fill(_rect(xs, ys, 0.16, 0.84, 0.47, 0.53), col)


@lru_cache(maxsize=8)
def tile_atlas(tile_size: int) -> np.ndarray:
    """uint8 ``[N_CODES, 2 (highlight), 5 (no agent, agent dir 0..3), tile, tile, 3]``."""
    n = tile_size * SUBDIVS
    ys, xs = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij")
    out = np.zeros((N_CODES, 2, 5, tile_size, tile_size, 3), np.uint8)
    for idx in range(N_CODES):
        t, c, s = idx // 18, (idx % 18) // 3, idx % 3
        if t in (E.UNSEEN, E.EMPTY, E.AGENT) and (c or s):
            continue
        base = np.zeros((n, n, 3), np.uint8)
        base[_rect(xs, ys, 0, 0.031, 0, 1)] = 100
        base[_rect(xs, ys, 0, 1, 0, 0.031)] = 100
        _draw_object(base, xs, ys, t, c, s)
        for a in range(5):
            img = base.copy()
            if a > 0:
                th = 0.5 * np.pi * (a - 1)
                rx = 0.5 + (xs - 0.5) * np.cos(-th) - (ys - 0.5) * np.sin(-th)
                ry = 0.5 + (ys - 0.5) * np.cos(-th) + (xs - 0.5) * np.sin(-th)
                img[_triangle(rx, ry, (0.12, 0.19), (0.87, 0.50), (0.12, 0.81))] = (255, 0, 0)
            for h in range(2):
                im = img
                if h:
                    im = (img + 0.30 * (255 - img.astype(np.float64))).clip(0, 255).astype(np.uint8)
                small = im.reshape(tile_size, SUBDIVS, tile_size, SUBDIVS, 3).astype(np.float64).mean(3).mean(1)
                out[idx, h, a] = small.astype(np.uint8)
    return out


def _compose(atlas: jax.Array, idx: jax.Array, hl: jax.Array, agent: jax.Array) -> jax.Array:
    """Tiles for ``[W, H]`` cells -> image ``[H * tile, W * tile, 3]``."""
    tiles = atlas[idx, hl.astype(jnp.int32), agent]  # [W, H, t, t, 3]
    w, h, t = tiles.shape[0], tiles.shape[1], tiles.shape[2]
    return tiles.transpose(1, 2, 0, 3, 4).reshape(h * t, w * t, 3)


def visible_cells(state: E.MiniGridState) -> jax.Array:
    """``[W, H]`` mask of the grid cells the agent sees (MiniGrid's highlight mask)."""
    cells = E.view_cells(state.grid, state.pos, state.dir)
    vis = E.process_vis(E.see_behind(cells))
    off = jnp.asarray(E.VIEW_OFFSETS)[state.dir]
    x, y = state.pos[0] + off[..., 0], state.pos[1] + off[..., 1]
    w, h = state.grid.shape
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h) & vis
    mask = jnp.zeros((w, h), jnp.bool_)
    return mask.at[jnp.where(inside, x, w), jnp.where(inside, y, h)].set(True, mode="drop")


def render_full(state: E.MiniGridState, tile_size: int = 32, highlight: bool = True) -> jax.Array:
    """The whole grid with the agent, its view highlighted (MiniGrid's ``render()`` in rgb_array)."""
    atlas = jnp.asarray(tile_atlas(tile_size))
    idx = code_index(state.grid)
    w, h = state.grid.shape
    x, y = np.meshgrid(np.arange(w), np.arange(h), indexing="ij")
    here = (jnp.asarray(x) == state.pos[0]) & (jnp.asarray(y) == state.pos[1])
    agent = jnp.where(here, state.dir + 1, 0)
    hl = visible_cells(state) if highlight else jnp.zeros((w, h), jnp.bool_)
    return _compose(atlas, idx, hl, agent)


def render_pov(state: E.MiniGridState, tile_size: int = 32) -> jax.Array:
    """The agent's 7x7 view as MiniGrid's ``agent_pov`` render (unseen cells black, seen ones lit)."""
    atlas = jnp.asarray(tile_atlas(tile_size))
    cells = E.view_cells(state.grid, state.pos, state.dir)
    vis = E.process_vis(E.see_behind(cells))
    cells = cells.at[E.VIEW // 2, E.VIEW - 1].set(jnp.where(state.carrying > 0, state.carrying, E.EMPTY))
    cells = jnp.where(vis, cells, E.EMPTY)
    agent = jnp.zeros((E.VIEW, E.VIEW), jnp.int32).at[E.VIEW // 2, E.VIEW - 1].set(4)
    return _compose(atlas, code_index(cells), vis, agent)
