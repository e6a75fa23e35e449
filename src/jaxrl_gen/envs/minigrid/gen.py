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


class Draws:
    """Random non-negative int32 words for one level, drawn by a single ``jax.random.bits`` call
    (generators need a few dozen numbers; one counter-based call is much cheaper than one key
    split and ``randint`` per number). ``int(lo, hi)`` is uniform on ``[lo, hi)`` up to a modulo
    bias below ``2**-25``."""

    def __init__(self, key: jax.Array, n: int = 64):
        self.words = (jax.random.bits(key, (n,), jnp.uint32) >> 1).astype(jnp.int32)
        self.used = 0

    def word(self, shape: tuple[int, ...] = ()) -> jax.Array:
        size = int(np.prod(shape)) if shape else 1
        if self.used + size > self.words.shape[0]:
            raise ValueError(f"level generator needs more than {self.words.shape[0]} random words")
        w = self.words[self.used: self.used + size]
        self.used += size
        return w.reshape(shape) if shape else w[0]

    def int(self, lo, hi, shape: tuple[int, ...] = ()) -> jax.Array:
        return lo + self.word(shape) % (hi - lo)


def permutation(rng: Draws, n: int) -> jax.Array:
    """A uniformly random permutation of ``range(n)`` (Fisher-Yates, unrolled)."""
    perm = jnp.arange(n, dtype=jnp.int32)
    idx = jnp.arange(n)
    for i in range(n - 1, 0, -1):
        j = rng.int(0, i + 1)
        pi, pj = perm[i], perm[j]
        perm = jnp.where(idx == i, pj, jnp.where(idx == j, pi, perm))
    return perm


def choose_index(word: jax.Array, mask: jax.Array) -> jax.Array:
    """A uniformly random flat index among the True entries of ``mask``, from one random word:
    the rank r of the chosen entry, found as the first place where the running count exceeds r."""
    flat = mask.reshape(-1)
    count = jnp.sum(flat, dtype=jnp.int32)
    r = word % jnp.maximum(count, 1)
    return jnp.argmax(jnp.cumsum(flat, dtype=jnp.int32) > r)


def choose_cell(word: jax.Array, mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """A uniformly random ``(x, y)`` among the True cells of ``mask`` and whether there was one."""
    flat = choose_index(word, mask)
    h = mask.shape[1]
    return jnp.stack([flat // h, flat % h]).astype(jnp.int32), jnp.any(mask)


def place_obj(word: jax.Array, grid: jax.Array, allowed: jax.Array, code: jax.Array | int) -> tuple[jax.Array, jax.Array]:
    """Put ``code`` on a uniformly random empty cell among ``allowed``; returns ``(grid, pos)``."""
    pos, _ = choose_cell(word, allowed & (grid == E.EMPTY))
    return grid.at[pos[0], pos[1]].set(code), pos


def place_agent(words: jax.Array, grid: jax.Array, allowed: jax.Array, front_check: bool) -> tuple[jax.Array, jax.Array]:
    """MiniGrid's ``place_agent`` (two random words): a uniform empty cell and a uniform direction.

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
        flat = choose_index(words[0], pairs)
        cell, d = flat // 4, flat % 4
        return jnp.stack([cell // h, cell % h]).astype(jnp.int32), d.astype(jnp.int32)
    pos, _ = choose_cell(words[0], ok)
    return pos, words[1] % 4
