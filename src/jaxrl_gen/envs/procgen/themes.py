"""Visual themes: procedurally generated backgrounds, colour palettes and sprites.

A :class:`Theme` is three integers: which background image, which palette (wall texture and the
colours of walls, agent and goal) and a horizontal background shift. Every level draws its theme
from its seed independently of its layout; :func:`render` functions accept any other theme, so the
same state can be shown under many looks (the robustness metrics of DrAC/IDAAC need exactly this).

Everything here is built once in NumPy from fixed seeds into small uint8 tables:

* backgrounds ``(NUM_BACKGROUNDS, BG_H, BG_W, 3)`` (index 0 is plain black, Procgen's
  ``use_backgrounds=False``); ``BG_W = 2 * BG_H`` so that scrolling games can pan across them;
* an atlas ``(NUM_PALETTES, NUM_TILES, SPRITE, SPRITE, 4)`` of RGBA tiles per game (see
  :func:`build_atlas`); alpha is 0 or 255 and transparent texels show the background.

Key and lock colours are the same in every palette (Procgen "preserves" their themes): they carry
meaning, since a key opens the lock of its colour.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

SPRITE = 16
BG_H, BG_W = 64, 128
NUM_BACKGROUNDS = 12
NUM_PALETTES = 10

# tile ids shared by all games
FLOOR, WALL, AGENT_L, AGENT_R, GOAL = 0, 1, 2, 3, 4
KEY0, LOCK0 = 5, 8  # keys 5..7 and locks 8..10, colours blue, green, red
NUM_TILES = 11
KEY_COLOURS = np.array([[60, 110, 235], [40, 190, 70], [225, 50, 50]], np.uint8)

BACKGROUND_NAMES = (
    "black", "vertical gradient", "horizontal gradient", "diagonal stripes", "floor tiles",
    "polka dots", "clouds", "starfield", "plasma", "bricks", "rings", "blueprint grid",
)


@struct.dataclass
class Theme:
    """How a state is drawn: background image, palette and background shift (all int32)."""

    background: jax.Array
    palette: jax.Array
    offset: jax.Array


def make_theme(background: int, palette: int, offset: int = 0) -> Theme:
    """A concrete theme from Python ints."""
    return Theme(jnp.int32(background), jnp.int32(palette), jnp.int32(offset))


def sample_theme(key: jax.Array, use_backgrounds: jax.Array, restrict_themes: jax.Array) -> Theme:
    """Draw a theme: uniform background (black if not ``use_backgrounds``), palette (0 if
    ``restrict_themes``) and shift."""
    kb, kp, ko = jax.random.split(key, 3)
    bg = jax.random.randint(kb, (), 1, NUM_BACKGROUNDS, dtype=jnp.int32)
    pal = jax.random.randint(kp, (), 0, NUM_PALETTES, dtype=jnp.int32)
    off = jax.random.randint(ko, (), 0, BG_W, dtype=jnp.int32)
    return Theme(
        background=jnp.where(use_backgrounds, bg, 0).astype(jnp.int32),
        palette=jnp.where(restrict_themes, 0, pal).astype(jnp.int32),
        offset=off,
    )


def other_backgrounds(theme: Theme, key: jax.Array, num: int) -> Theme:
    """``num`` themes (a batched :class:`Theme`) equal to ``theme`` except for the background, drawn
    uniformly from the non-black backgrounds other than its own: the "same observation, another
    background" variants that the DrAC/IDAAC robustness metrics compare."""
    own = theme.background
    choices = jnp.where(own > 0, NUM_BACKGROUNDS - 2, NUM_BACKGROUNDS - 1)
    draw = 1 + jnp.floor(jax.random.uniform(key, (num,)) * choices).astype(jnp.int32)
    bg = jnp.where((own > 0) & (draw >= own), draw + 1, draw)
    return Theme(bg, jnp.broadcast_to(theme.palette, (num,)), jnp.broadcast_to(theme.offset, (num,)))


# --- colours and noise --------------------------------------------------------------------------


def _hsv(h: float, s: float, v: float) -> np.ndarray:
    return np.array(colorsys.hsv_to_rgb(h % 1.0, s, v)) * 255.0


def _value_noise(rng: np.random.Generator, h: int, w: int, cell: int) -> np.ndarray:
    """Smooth noise in [0, 1], periodic horizontally so scrolling wraps seamlessly."""
    gh, gw = h // cell + 2, w // cell
    grid = rng.random((gh, gw))
    y = np.arange(h) / cell
    x = np.arange(w) / cell
    y0, x0 = np.floor(y).astype(int), np.floor(x).astype(int)
    ty, tx = y - y0, x - x0
    ty, tx = ty * ty * (3 - 2 * ty), tx * tx * (3 - 2 * tx)
    g = lambda yy, xx: grid[yy[:, None], (xx % gw)[None, :]]
    top = g(y0, x0) * (1 - tx) + g(y0, x0 + 1) * tx
    bot = g(y0 + 1, x0) * (1 - tx) + g(y0 + 1, x0 + 1) * tx
    return top * (1 - ty[:, None]) + bot * ty[:, None]


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a * (1 - t[..., None]) + b * t[..., None]


# --- backgrounds --------------------------------------------------------------------------------


def _background(i: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + i)
    h, w = BG_H, BG_W
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    hue = rng.random()
    c1, c2 = _hsv(hue, 0.6, 0.55), _hsv(hue + 0.15 + 0.3 * rng.random(), 0.7, 0.25)
    name = BACKGROUND_NAMES[i]
    if name == "black":
        img = np.zeros((h, w, 3))
    elif name == "vertical gradient":
        img = _mix(c1, c2, y / (h - 1))
    elif name == "horizontal gradient":
        img = _mix(c1, c2, 0.5 - 0.5 * np.cos(2 * np.pi * x / w))
    elif name == "diagonal stripes":
        img = _mix(c1, c2, ((x + y) // 8 % 2).astype(float))
    elif name == "floor tiles":
        grout = (x % 16 < 1) | (y % 16 < 1)
        shade = 0.85 + 0.15 * ((x // 16 + y // 16) % 2)
        img = np.where(grout[..., None], c2 * 0.6, c1[None, None] * shade[..., None])
    elif name == "polka dots":
        d = np.hypot((x % 16) - 8, (y % 16) - 8)
        img = _mix(c2, c1, (d < 4).astype(float))
    elif name == "clouds":
        n = 0.6 * _value_noise(rng, h, w, 16) + 0.4 * _value_noise(rng, h, w, 8)
        img = _mix(_hsv(0.58, 0.5, 0.8), np.full(3, 235.0), np.clip(n * 1.4 - 0.3, 0, 1))
    elif name == "starfield":
        img = np.tile(_hsv(0.65, 0.6, 0.12), (h, w, 1))
        stars = rng.random((h, w)) < 0.04
        img[stars] = 160 + 95 * rng.random((stars.sum(), 1))
    elif name == "plasma":
        t = np.sin(x / 7.0) + np.sin(y / 5.0) + np.sin((x + y) / 9.0) + np.sin(np.hypot(x - 64, y - 32) / 6.0)
        img = np.stack([np.sin(t * 1.5 + k * 2.1 + hue * 6) * 0.5 + 0.5 for k in range(3)], -1) * 200
    elif name == "bricks":
        row = y // 8
        xs = x + 8 * (row % 2)
        mortar = (y % 8 < 1) | (xs % 16 < 1)
        jitter = _value_noise(rng, h, w, 4)[..., None] * 40
        img = np.where(mortar[..., None], np.full(3, 200.0), _hsv(0.03, 0.7, 0.6)[None, None] + jitter - 20)
    elif name == "rings":
        d = np.hypot(((x + 32) % 64) - 32, y - 32)
        img = _mix(c1, c2, (np.sin(d / 2.5) * 0.5 + 0.5))
    elif name == "blueprint grid":
        lines = (x % 8 < 1) | (y % 8 < 1)
        major = (x % 32 < 1) | (y % 32 < 1)
        img = np.tile(_hsv(0.6, 0.8, 0.45), (h, w, 1))
        img[lines] = _hsv(0.6, 0.4, 0.7)
        img[major] = _hsv(0.6, 0.1, 0.95)
    else:  # pragma: no cover - names and count are kept in sync above
        raise ValueError(name)
    return np.clip(img, 0, 255).astype(np.uint8)


@lru_cache(maxsize=None)
def backgrounds() -> np.ndarray:
    """All background images, ``(NUM_BACKGROUNDS, BG_H, BG_W, 3)`` uint8."""
    return np.stack([_background(i) for i in range(NUM_BACKGROUNDS)])


# --- palettes and wall textures -----------------------------------------------------------------


@dataclass(frozen=True)
class _Palette:
    wall: np.ndarray
    wall_dark: np.ndarray
    wall_style: int
    agent: np.ndarray
    goal: np.ndarray


def _palette(i: int) -> _Palette:
    if i == 0:  # close to Procgen Maze's look: sand walls, grey mouse, yellow cheese
        return _Palette(np.array([222, 190, 130.0]), np.array([180, 140, 80.0]), 0,
                        np.array([150, 150, 160.0]), np.array([250, 210, 40.0]))
    rng = np.random.default_rng(2000 + i)
    h = (i - 1) / (NUM_PALETTES - 1) + 0.03 * rng.random()  # wall hues spread around the circle
    return _Palette(
        wall=_hsv(h, 0.45 + 0.3 * rng.random(), 0.6 + 0.25 * rng.random()),
        wall_dark=_hsv(h + 0.02, 0.7, 0.3 + 0.15 * rng.random()),
        wall_style=int(i % 5),
        agent=_hsv(h + 0.5, 0.25 + 0.35 * rng.random(), 0.95),
        goal=_hsv(h + (0.3 if rng.random() < 0.5 else 0.7), 0.85, 1.0),
    )


def _wall_texture(p: _Palette, rng: np.random.Generator) -> np.ndarray:
    """An opaque, bevelled wall block in one of five styles."""
    s = SPRITE
    y, x = np.mgrid[0:s, 0:s]
    if p.wall_style == 0:  # sand: speckled
        t = (rng.random((s, s)) < 0.15).astype(float) * 0.5
    elif p.wall_style == 1:  # bricks
        xs = x + 4 * ((y // 8) % 2)
        t = ((y % 8 == 7) | (xs % 8 == 7)).astype(float) * 0.7
    elif p.wall_style == 2:  # plain with an inset panel
        t = ((np.abs(x - 7.5) < 4) & (np.abs(y - 7.5) < 4)).astype(float) * 0.3
    elif p.wall_style == 3:  # diagonal hatching
        t = ((x + y) % 8 < 2).astype(float) * 0.4
    else:  # cobbles
        t = (np.hypot((x % 8) - 3.5, (y % 8) - 3.5) > 3.4).astype(float) * 0.6
    img = _mix(p.wall, p.wall_dark, t)
    img[(y < 2) | (x < 2)] = np.clip(p.wall * 1.25 + 20, 0, 255)
    img[(y >= s - 2) | (x >= s - 2)] = p.wall_dark * 0.8
    return np.concatenate([img, np.full((s, s, 1), 255.0)], -1)


# --- sprites --------------------------------------------------------------------------------------

Sprite = Callable[[np.ndarray], np.ndarray]


def _canvas() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    y, x = np.mgrid[0:SPRITE, 0:SPRITE].astype(np.float64) + 0.5
    return np.zeros((SPRITE, SPRITE, 4)), y, x


def _paint(img: np.ndarray, mask: np.ndarray, colour: np.ndarray) -> None:
    img[mask, :3] = colour
    img[mask, 3] = 255


def _outlined(mask: np.ndarray) -> np.ndarray:
    p = np.pad(mask, 1)
    grown = p[:-2, 1:-1] | p[2:, 1:-1] | p[1:-1, :-2] | p[1:-1, 2:] | mask
    return grown & ~mask


def mouse(colour: np.ndarray) -> np.ndarray:
    """The maze agent, facing left."""
    img, y, x = _canvas()
    body = ((x - 9) / 5.5) ** 2 + ((y - 10) / 4) ** 2 < 1
    head = ((x - 5) / 3.5) ** 2 + ((y - 8.5) / 3) ** 2 < 1
    ears = (np.hypot(x - 6.5, y - 4.5) < 2.2) | (np.hypot(x - 9.5, y - 5) < 2.2)
    tail = (np.abs(y - (11 + 0.25 * (x - 14))) < 0.8) & (x > 14)
    shape = body | head | ears | tail
    _paint(img, _outlined(shape), np.array([30, 30, 30.0]))
    _paint(img, shape, colour)
    _paint(img, (np.hypot(x - 6.5, y - 4.5) < 1.1) | (np.hypot(x - 9.5, y - 5) < 1.1), np.array([240, 150, 170.0]))
    _paint(img, np.hypot(x - 4, y - 8) < 0.9, np.array([10, 10, 10.0]))
    _paint(img, np.hypot(x - 1.5, y - 9.5) < 1.0, np.array([240, 120, 150.0]))
    return img


def cheese(colour: np.ndarray) -> np.ndarray:
    """Procgen Maze's goal: a wedge of cheese."""
    img, y, x = _canvas()
    wedge = (y > 4) & (y < 13) & (x > 2) & (x < 14) & (y - 4 > (14 - x) * 0.6)
    _paint(img, _outlined(wedge), np.array([90, 60, 10.0]))
    _paint(img, wedge, colour)
    holes = (np.hypot(x - 10, y - 10) < 1.4) | (np.hypot(x - 6.5, y - 11) < 1.0) | (np.hypot(x - 12, y - 7) < 0.9)
    _paint(img, holes & wedge, colour * 0.65)
    return img


def gem(colour: np.ndarray) -> np.ndarray:
    """Heist's goal: a gem."""
    img, y, x = _canvas()
    shape = (np.abs(x - 8) / 6 + np.abs(y - 8.5) / 6.5 < 1) & (y > 3)
    _paint(img, _outlined(shape), np.array([40, 30, 10.0]))
    _paint(img, shape, colour)
    _paint(img, shape & (x < 8) & (y < 8.5), np.clip(colour * 1.3 + 40, 0, 255))
    return img


def astronaut(colour: np.ndarray) -> np.ndarray:
    """Heist's agent."""
    img, y, x = _canvas()
    helmet = np.hypot(x - 8, y - 6) < 4.5
    body = (np.abs(x - 8) < 4) & (y > 9) & (y < 15)
    shape = helmet | body
    _paint(img, _outlined(shape), np.array([20, 20, 30.0]))
    _paint(img, shape, colour)
    _paint(img, ((x - 6.5) / 2.6) ** 2 + ((y - 6) / 1.8) ** 2 < 1, np.array([40, 60, 110.0]))
    return img


def explorer(colour: np.ndarray) -> np.ndarray:
    """The agent of the scrolling game: a round creature looking left."""
    img, y, x = _canvas()
    shape = (np.hypot(x - 8, y - 8.5) < 6) | ((np.abs(x - 5) < 1.2) & (y > 13)) | ((np.abs(x - 11) < 1.2) & (y > 13))
    _paint(img, _outlined(shape), np.array([20, 20, 20.0]))
    _paint(img, shape, colour)
    _paint(img, (np.hypot(x - 5, y - 7) < 1.8) | (np.hypot(x - 9, y - 7) < 1.8), np.array([250, 250, 250.0]))
    _paint(img, (np.hypot(x - 4.5, y - 7) < 0.9) | (np.hypot(x - 8.5, y - 7) < 0.9), np.array([0, 0, 0.0]))
    return img


def flag(colour: np.ndarray) -> np.ndarray:
    """The goal of the scrolling game: a flag."""
    img, y, x = _canvas()
    pole = (np.abs(x - 4) < 1) & (y > 1) & (y < 15)
    cloth = (x > 4.5) & (x < 14) & (y > 2) & (y < 9) & (np.abs(y - 5.5) < 3.5 * (14 - x) / 9.5)
    _paint(img, _outlined(pole | cloth), np.array([20, 20, 20.0]))
    _paint(img, pole, np.array([200, 200, 200.0]))
    _paint(img, cloth, colour)
    return img


def key_sprite(colour: np.ndarray) -> np.ndarray:
    """A key of the given colour."""
    img, y, x = _canvas()
    ring = (np.hypot(x - 5, y - 8) < 3.5) & (np.hypot(x - 5, y - 8) > 1.5)
    shaft = (x > 7.5) & (x < 15) & (np.abs(y - 8) < 1.2)
    teeth = ((np.abs(x - 12) < 0.8) | (np.abs(x - 14) < 0.8)) & (y > 8) & (y < 11.5)
    shape = ring | shaft | teeth
    _paint(img, _outlined(shape), np.array([15, 15, 15.0]))
    _paint(img, shape, colour)
    return img


def lock_sprite(colour: np.ndarray) -> np.ndarray:
    """A lock: an opaque block in the key's colour with a padlock on it (Procgen draws locks as
    blocks)."""
    img, y, x = _canvas()
    _paint(img, np.ones((SPRITE, SPRITE), bool), colour * 0.8)
    body = (np.abs(x - 8) < 4.5) & (y > 7) & (y < 14)
    shackle = (np.hypot(x - 8, y - 7) < 3.5) & (np.hypot(x - 8, y - 7) > 2) & (y < 7.5)
    _paint(img, body | shackle, np.array([30, 30, 30.0]))
    _paint(img, (np.hypot(x - 8, y - 10) < 1.2) | ((np.abs(x - 8) < 0.6) & (y > 10) & (y < 12.5)), colour)
    return img


def build_atlas(agent: Sprite, goal: Sprite) -> np.ndarray:
    """RGBA tiles ``(NUM_PALETTES, NUM_TILES, SPRITE, SPRITE, 4)`` uint8 for one game."""
    tiles = np.zeros((NUM_PALETTES, NUM_TILES, SPRITE, SPRITE, 4))
    for i in range(NUM_PALETTES):
        p = _palette(i)
        rng = np.random.default_rng(3000 + i)
        tiles[i, WALL] = _wall_texture(p, rng)
        a = agent(p.agent)
        tiles[i, AGENT_L] = a
        tiles[i, AGENT_R] = a[:, ::-1]
        tiles[i, GOAL] = goal(p.goal)
        for k in range(3):
            tiles[i, KEY0 + k] = key_sprite(KEY_COLOURS[k].astype(float))
            tiles[i, LOCK0 + k] = lock_sprite(KEY_COLOURS[k].astype(float))
    return np.clip(tiles, 0, 255).astype(np.uint8)
