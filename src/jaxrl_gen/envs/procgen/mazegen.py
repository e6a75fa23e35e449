"""Randomised-Kruskal mazes with fixed shapes, in pure JAX.

Procgen's ``MazeGen::generate_maze`` visits the walls between adjacent cells in a uniformly random
order and carves a wall whenever the two cells it separates are not yet connected. That is Kruskal's
algorithm on the cell graph with the visiting order as edge weights, and since the weights are
distinct its result is *the* minimum spanning tree for those weights. We draw the order as a random
permutation of the walls and compute the same tree with Borůvka's algorithm, whose rounds are data
parallel (every component picks its lightest outgoing wall at once, then components are merged by
pointer jumping). ``ceil(log2(cells))`` rounds always suffice, so the whole generator is a fixed,
loop-free program (the rounds are unrolled, so a GPU never waits on a loop condition): cheap to
``vmap`` and to run on every auto-reset. ``tests/test_procgen_maze.py``
checks it edge for edge against a sequential Kruskal on the same order.

Node ``(r, c)`` of a ``rows x cols`` node grid sits at maze cell ``(2r, 2c)``; the maze is
``(2 rows - 1) x (2 cols - 1)`` cells. Only the top-left ``kr x kc`` nodes (traced) are used, so one
compiled generator serves every maze size up to the static maximum.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np


def _edges(rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Endpoints of all walls: horizontal ones first (row-major), then vertical ones."""
    node = np.arange(rows * cols).reshape(rows, cols)
    hu, hv = node[:, :-1].ravel(), node[:, 1:].ravel()
    vu, vv = node[:-1, :].ravel(), node[1:, :].ravel()
    return np.concatenate([hu, vu]).astype(np.int32), np.concatenate([hv, vv]).astype(np.int32), hu.size


def wall_order(key: jax.Array, rows: int, cols: int) -> jax.Array:
    """The order in which Kruskal visits the walls: a uniformly random permutation of wall ids."""
    u, _, _ = _edges(rows, cols)
    return jax.random.permutation(key, u.size).astype(jnp.int32)


def active_walls(kr: jax.Array, kc: jax.Array, rows: int, cols: int) -> jax.Array:
    """Which walls join two of the ``kr x kc`` used nodes (bool over wall ids)."""
    u_np, v_np, _ = _edges(rows, cols)
    u, v = jnp.asarray(u_np), jnp.asarray(v_np)
    return (u // cols < kr) & (u % cols < kc) & (v // cols < kr) & (v % cols < kc)


def spanning_tree(order: jax.Array, kr: jax.Array, kc: jax.Array, rows: int, cols: int) -> jax.Array:
    """Walls carved by Kruskal visiting walls in ``order``, restricted to the ``kr x kc`` nodes.

    Returns a bool vector over all ``rows*(cols-1) + (rows-1)*cols`` wall ids.
    """
    u_np, v_np, _ = _edges(rows, cols)
    num_nodes, num_edges = rows * cols, u_np.size
    u, v = jnp.asarray(u_np), jnp.asarray(v_np)
    active = active_walls(kr, kc, rows, cols)
    inf = num_edges
    rank = jnp.zeros(num_edges, jnp.int32).at[order].set(jnp.arange(num_edges, dtype=jnp.int32))
    rank = jnp.where(active, rank, inf)
    # rank -> wall id, with a dump slot for "no wall"
    by_rank = jnp.concatenate([order, jnp.array([num_edges], jnp.int32)])
    u_ext = jnp.concatenate([u, jnp.zeros(1, jnp.int32)])
    v_ext = jnp.concatenate([v, jnp.zeros(1, jnp.int32)])
    idx = jnp.arange(num_nodes, dtype=jnp.int32)
    steps = max(1, math.ceil(math.log2(num_nodes)))

    def round_(_, carry):
        label, carved = carry
        lu, lv = label[u], label[v]
        w = jnp.where(lu != lv, rank, inf)
        best = jnp.full(num_nodes, inf, jnp.int32).at[lu].min(w).at[lv].min(w)
        has = best < inf  # only component roots receive a finite minimum
        wall = by_rank[best]
        a, b = label[u_ext[wall]], label[v_ext[wall]]
        parent = jnp.where(has, jnp.where(a == idx, b, a), idx)
        # two components that picked the same wall point at each other: the smaller becomes root
        mutual = (parent[parent] == idx) & (idx < parent)
        parent = jnp.where(mutual, idx, parent)
        carved = carved.at[jnp.where(has, wall, num_edges)].set(True)
        for _ in range(steps):  # pointer jumping: trees of depth < 2**steps collapse to roots
            parent = parent[parent]
        return parent[label], carved

    carved = jnp.zeros(num_edges + 1, jnp.bool_)
    _, carved = jax.lax.fori_loop(0, steps, round_, (idx, carved), unroll=True)
    return carved[:num_edges]


def maze_cells(carved: jax.Array, kr: jax.Array, kc: jax.Array, rows: int, cols: int) -> jax.Array:
    """Free cells of the ``(2 rows - 1) x (2 cols - 1)`` maze given the carved walls."""
    n_h = rows * (cols - 1)
    h_open = carved[:n_h].reshape(rows, cols - 1)
    v_open = carved[n_h:].reshape(rows - 1, cols)
    r = jnp.arange(rows)[:, None]
    c = jnp.arange(cols)[None, :]
    nodes = (r < kr) & (c < kc)
    free = jnp.zeros((2 * rows - 1, 2 * cols - 1), jnp.bool_)
    free = free.at[::2, ::2].set(nodes)
    free = free.at[::2, 1::2].set(h_open)
    free = free.at[1::2, ::2].set(v_open)
    return free


def kruskal_maze(key: jax.Array, kr: jax.Array, kc: jax.Array, rows: int, cols: int) -> jax.Array:
    """A random perfect maze on ``kr x kc`` nodes inside a ``(2 rows - 1) x (2 cols - 1)`` array."""
    order = wall_order(key, rows, cols)
    return maze_cells(spanning_tree(order, kr, kc, rows, cols), kr, kc, rows, cols)


def place(cells: jax.Array, top: jax.Array, left: jax.Array, shape: tuple[int, int]) -> jax.Array:
    """Paste the bool array ``cells`` into an all-False array of ``shape`` at ``(top, left)``.

    Parts falling outside ``shape`` are dropped; ``top``/``left`` may be traced.
    """
    h, w = cells.shape
    y = jnp.arange(shape[0])[:, None] - top
    x = jnp.arange(shape[1])[None, :] - left
    inside = (y >= 0) & (y < h) & (x >= 0) & (x < w)
    return inside & cells[jnp.clip(y, 0, h - 1), jnp.clip(x, 0, w - 1)]


def random_cell(key: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random ``(row, col)`` among the True cells of ``mask`` (int32)."""
    score = jnp.where(mask, jax.random.uniform(key, mask.shape), -1.0)
    flat = jnp.argmax(score.ravel())
    return jnp.stack([flat // mask.shape[1], flat % mask.shape[1]]).astype(jnp.int32)


def neighbour_count(free: jax.Array) -> jax.Array:
    """Number of free 4-neighbours of every cell (out of bounds counts as blocked)."""
    p = jnp.pad(free, 1).astype(jnp.int32)
    return p[:-2, 1:-1] + p[2:, 1:-1] + p[1:-1, :-2] + p[1:-1, 2:]


def dilate(mask: jax.Array) -> jax.Array:
    """``mask`` grown by one cell in the four grid directions."""
    p = jnp.pad(mask, 1)
    return mask | p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:]
