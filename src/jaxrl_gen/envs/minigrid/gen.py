"""Level-generation helpers shared by the task families (pure JAX, fixed shapes).

MiniGrid places objects by rejection sampling: draw a cell uniformly in a rectangle until it is
empty (and passes a filter). That is the uniform distribution over the accepted cells, which
:func:`choose_cell` samples directly (one draw, no loop).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.minigrid import engine as E


def coords(width: int, height: int) -> tuple[jax.Array, jax.Array]:
    """``[W, H]`` arrays of x and y."""
    x, y = np.meshgrid(np.arange(width), np.arange(height), indexing="ij")
    return jnp.asarray(x, jnp.int32), jnp.asarray(y, jnp.int32)


def in_rect(x: jax.Array, y: jax.Array, top: jax.Array, size: jax.Array) -> jax.Array:
    """Cells of the rectangle ``[top, top + size)`` (MiniGrid's ``place_obj(top, size)`` area)."""
    return (x >= top[0]) & (x < top[0] + size[0]) & (y >= top[1]) & (y < top[1] + size[1])


def choose_cell(key: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A uniformly random ``(x, y)`` among the True cells of ``mask`` and whether there was one."""
    u = jax.random.uniform(key, mask.shape)
    flat = jnp.argmax(jnp.where(mask, u, -1.0).reshape(-1))
    h = mask.shape[1]
    return jnp.stack([flat // h, flat % h]).astype(jnp.int32), jnp.any(mask)


def place_obj(key: jax.Array, grid: jax.Array, allowed: jax.Array, code: jax.Array | int) -> tuple[jax.Array, jax.Array]:
    """Put ``code`` on a uniformly random empty cell among ``allowed``; returns ``(grid, pos)``."""
    pos, _ = choose_cell(key, allowed & (grid == E.EMPTY))
    return grid.at[pos[0], pos[1]].set(code), pos


def place_agent(key: jax.Array, grid: jax.Array, allowed: jax.Array, front_check: bool) -> tuple[jax.Array, jax.Array]:
    """MiniGrid's ``place_agent``: a uniform empty cell and a uniform direction.

    With ``front_check`` (RoomGrid's version) the draw is repeated until the cell in front is
    empty or a wall, i.e. uniform over the (cell, direction) pairs with that property.
    """
    w, h = grid.shape
    x, y = coords(w, h)
    ok = allowed & (grid == E.EMPTY)
    if front_check:
        vec = E.DIR_TO_VEC
        fronts = []
        for d in range(4):
            fx = jnp.clip(x + vec[d, 0], 0, w - 1)
            fy = jnp.clip(y + vec[d, 1], 0, h - 1)
            f = grid[fx, fy]
            fronts.append(ok & ((f == E.EMPTY) | (E.cell_type(f) == E.WALL)))
        pairs = jnp.stack(fronts, -1)  # [W, H, 4]
        u = jax.random.uniform(key, pairs.shape)
        flat = jnp.argmax(jnp.where(pairs, u, -1.0).reshape(-1))
        cell, d = flat // 4, flat % 4
        return jnp.stack([cell // h, cell % h]).astype(jnp.int32), d.astype(jnp.int32)
    k1, k2 = jax.random.split(key)
    pos, _ = choose_cell(k1, ok)
    return pos, jax.random.randint(k2, (), 0, 4)
