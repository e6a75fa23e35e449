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


def choose_index(key: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random flat index among the True entries of ``mask`` (one random number: the
    rank r of the chosen entry, found as the first place where the running count exceeds r)."""
    flat = mask.reshape(-1)
    count = jnp.sum(flat, dtype=jnp.int32)
    r = jax.random.randint(key, (), 0, jnp.maximum(count, 1))
    return jnp.argmax(jnp.cumsum(flat, dtype=jnp.int32) > r)


def choose_cell(key: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A uniformly random ``(x, y)`` among the True cells of ``mask`` and whether there was one."""
    flat = choose_index(key, mask)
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
    ok = allowed & (grid == E.EMPTY)
    if front_check:
        padded = jnp.pad(grid, 1, constant_values=E.WALL_CODE)
        fronts = []
        for dx, dy in E.DIR_TO_VEC:
            f = padded[1 + dx: 1 + dx + w, 1 + dy: 1 + dy + h]
            fronts.append(ok & ((f == E.EMPTY) | (E.cell_type(f) == E.WALL)))
        pairs = jnp.stack(fronts, -1)  # [W, H, 4]
        flat = choose_index(key, pairs)
        cell, d = flat // 4, flat % 4
        return jnp.stack([cell // h, cell % h]).astype(jnp.int32), d.astype(jnp.int32)
    k1, k2 = jax.random.split(key)
    pos, _ = choose_cell(k1, ok)
    return pos, jax.random.randint(k2, (), 0, 4)
