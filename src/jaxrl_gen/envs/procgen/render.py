"""Rendering a grid of tile ids into an RGB image by gathers and masks.

Per image: one gather of tile ids (which world cell each pixel shows), one gather of RGBA texels
from the theme's atlas (tile id, position inside the tile) and one gather from the background;
transparent texels show the background. Which cell and texel each pixel samples is fixed for
full-view games and precomputed in NumPy; scrolling games add the camera offset with integer
arithmetic. No Python loop over pixels; everything batches under ``vmap``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.procgen import themes as th
from jaxrl_gen.envs.procgen.themes import Theme


def _check_size(size: int) -> None:
    if not isinstance(size, int) or size < 16:
        raise ValueError(f"render size must be an int >= 16, got {size!r}")


class TileRenderer:
    """Draws ``(rows, cols)`` tile-id grids with a game's atlas and the shared backgrounds.

    ``full_view`` scales the whole grid into the image (Procgen's easy/hard modes);
    ``scrolled`` shows a window of ``view`` cells centred by the caller's camera.
    """

    def __init__(self, atlas: np.ndarray, rows: int, cols: int):
        self.rows, self.cols = rows, cols
        self.atlas = jnp.asarray(atlas.reshape(-1, 4))
        self.backgrounds = jnp.asarray(th.backgrounds().reshape(-1, 3))
        self.num_tiles = atlas.shape[1]

    def _compose(self, tile: jax.Array, su: jax.Array, sv: jax.Array, theme: Theme, size: int, shift: jax.Array) -> jax.Array:
        """Texels of ``tile`` at texel coordinates ``(su, sv)`` over the background; ``size`` is
        the image height, which maps onto the background's 64 rows."""
        s = th.SPRITE
        idx = ((theme.palette * self.num_tiles + tile) * s + su) * s + sv
        rgba = self.atlas[idx]
        by = (jnp.arange(tile.shape[0]) * th.BG_H // size)[:, None]
        bx = (jnp.arange(tile.shape[1]) * 64 // size)[None, :]
        bx = (bx + theme.offset + shift) % th.BG_W
        bg = self.backgrounds[(theme.background * th.BG_H + by) * th.BG_W + bx]
        return jnp.where(rgba[..., 3:] > 0, rgba[..., :3], bg)

    def full_view(self, tiles: jax.Array, theme: Theme, size: int = 64, width: int | None = None) -> jax.Array:
        """The whole grid scaled into a ``size x width x 3`` uint8 image (nearest texel);
        ``width`` defaults to ``size``."""
        _check_size(size)
        width = size if width is None else width
        ry, su = _sample_axis(self.rows, size)
        rx, sv = _sample_axis(self.cols, width)
        tile = tiles[ry[:, None], rx[None, :]].astype(jnp.int32)
        return self._compose(tile, su[:, None], sv[None, :], theme, size, jnp.int32(0))

    def scrolled(self, tiles: jax.Array, centre: jax.Array, theme: Theme, view: int, size: int = 64,
                 outside: int = th.WALL) -> jax.Array:
        """A ``view x view``-cell window centred on cell ``centre`` (row, col), ``size`` px wide.

        Cells outside the grid are drawn as ``outside``; the background pans at half the speed
        of the camera (parallax), so every frame of a level shows a slightly different background.
        """
        _check_size(size)
        if size % view:
            raise ValueError(f"render size {size} must be a multiple of the view ({view} cells)")
        cell_px = size // view
        s = th.SPRITE
        pix = jnp.arange(size, dtype=jnp.int32)
        # world pixel of the image's top-left corner, in units of this render size
        top = centre[0] * cell_px + cell_px // 2 - size // 2
        left = centre[1] * cell_px + cell_px // 2 - size // 2
        wy, wx = top + pix, left + pix
        cy, cx = jnp.floor_divide(wy, cell_px), jnp.floor_divide(wx, cell_px)
        su, sv = (wy % cell_px) * s // cell_px, (wx % cell_px) * s // cell_px
        in_y = (cy >= 0) & (cy < self.rows)
        in_x = (cx >= 0) & (cx < self.cols)
        tile = tiles[jnp.clip(cy, 0, self.rows - 1)[:, None], jnp.clip(cx, 0, self.cols - 1)[None, :]]
        tile = jnp.where(in_y[:, None] & in_x[None, :], tile.astype(jnp.int32), outside)
        shift = (left * 64 // size) // 2
        return self._compose(tile, su[:, None], sv[None, :], theme, size, shift)


def _sample_axis(cells: int, size: int) -> tuple[np.ndarray, np.ndarray]:
    """For each pixel along an axis: the cell it shows and the texel row inside that cell."""
    pos = (np.arange(size) + 0.5) * cells / size
    cell = np.floor(pos).astype(np.int32)
    texel = np.floor((pos - cell) * th.SPRITE).astype(np.int32)
    return cell, np.clip(texel, 0, th.SPRITE - 1)


def stamp(img: jax.Array, sprite: np.ndarray, top: int, left: int, visible: jax.Array) -> jax.Array:
    """Draw an RGBA ``sprite`` (already at screen size) onto ``img`` at a fixed place if ``visible``."""
    h, w = sprite.shape[:2]
    region = img[top:top + h, left:left + w]
    draw = jnp.logical_and(visible, jnp.asarray(sprite[..., 3:] > 0))
    return img.at[top:top + h, left:left + w].set(jnp.where(draw, jnp.asarray(sprite[..., :3]), region))


def resize_sprite(sprite: np.ndarray, size: int) -> np.ndarray:
    """Nearest-neighbour resize of a square RGBA sprite."""
    idx = np.floor((np.arange(size) + 0.5) * sprite.shape[0] / size).astype(int)
    return sprite[idx[:, None], idx[None, :]]
