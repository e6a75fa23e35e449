"""Figures of a played exploration agent over one level's full grid (thesis Fig. 5.6, 5.7, 5.9): the
intrinsic reward per cell in three colour channels by action group, state-visitation counts per cell,
and the door depth that reads as "rooms reached"."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.algos import exploration as X
from jaxrl_gen.analysis.tables import FORWARD, INTERACT, TURNS
from jaxrl_gen.plots import pyplot

#: heatmap channels (R, G, B): turns red, interactions green, forward blue (Fig. 5.6/5.7)
CHANNELS = (("turn left/right", TURNS, (1.0, 0.0, 0.0)), ("interact (toggle/pickup/drop)", INTERACT, (0.0, 1.0, 0.0)),
            ("forward", FORWARD, (0.0, 0.0, 1.0)))


def first_state(trainer: Any, level: int) -> Any:
    """The level's first state (base env state, numpy leaves)."""
    _, st = trainer.env.reset_to_level(jnp.int32(level), trainer.env_params)
    return jax.tree_util.tree_map(np.asarray, X.base_state(st))


def _level(trainer: Any, level: int, tile: int):
    """The level's first state (base env state, numpy) and its render ``[H*tile, W*tile, 3]``."""
    s = first_state(trainer, level)
    img = np.asarray(trainer.env.render(s, tile, highlight=False)).astype(np.float64) / 255.0
    # grey, so that colour in a figure only ever means the data (the goal tile is green)
    grey = img @ np.array([0.299, 0.587, 0.114])
    return s, np.repeat(grey[..., None], 3, -1)


def _crop(grid: np.ndarray) -> tuple[slice, slice]:
    """Cells ``[x, y]`` of the bounding box of the level's walls, doors and objects (MultiRoom
    leaves most of its 25x25 grid empty outside the rooms)."""
    from jaxrl_gen.envs.minigrid import engine as E

    xs, ys = np.nonzero(~np.isin(grid & 15, (E.EMPTY, E.UNSEEN)))
    if xs.size == 0:
        return slice(0, grid.shape[0]), slice(0, grid.shape[1])
    return slice(xs.min(), xs.max() + 1), slice(ys.min(), ys.max() + 1)


def _cells_to_pixels(a: np.ndarray, tile: int) -> np.ndarray:
    """``[W, H, ...]`` per cell -> ``[H*tile, W*tile, ...]`` image."""
    return np.repeat(np.repeat(np.swapaxes(a, 0, 1), tile, 0), tile, 1)


def _mark_cells(ax: Any, s: Any, xs: slice, ys: slice, tile: int) -> None:
    from matplotlib import patheffects
    from matplotlib.patches import Rectangle

    from jaxrl_gen.envs.minigrid import engine as E

    g = s.grid[xs, ys]
    t, inner = g & 15, (g >> 9) & 15
    letters = {E.DOOR: "D", E.KEY: "K", E.BALL: "B", E.BOX: "X", E.GOAL: "G"}
    fx = [patheffects.withStroke(linewidth=2.5, foreground="black")]
    target = int(s.target)
    for x in range(g.shape[0]):
        for y in range(g.shape[1]):
            c = int(t[x, y])
            letter = "K" if c == E.BOX and inner[x, y] == E.KEY else letters.get(c)
            if letter:
                ax.text((x + 0.5) * tile, (y + 0.5) * tile, letter, color="white", ha="center", va="center",
                        fontsize=max(7, tile // 2), fontweight="bold", path_effects=fx)
            if c == E.GOAL or (target and int(g[x, y]) == target):
                ax.add_patch(Rectangle((x * tile, y * tile), tile, tile, fill=False, ec="yellow", lw=2))
    px, py = int(s.pos[0]) - xs.start, int(s.pos[1]) - ys.start
    ax.text((px + 0.5) * tile, (py + 0.5) * tile, "A", color="white", ha="center", va="center",
            fontsize=max(7, tile // 2), fontweight="bold", path_effects=fx)


def _figure(img_cells: tuple[int, int], tile: int, ncb: int):
    plt = pyplot()
    from matplotlib.gridspec import GridSpec

    w, h = img_cells
    side = max(4.0, min(9.0, 0.32 * max(w, h)))
    fig = plt.figure(figsize=(max(4.5, side * w / max(w, h)) + 1.6, max(3.8, side * h / max(w, h) + 1.0)))
    gs = GridSpec(ncb, 2, width_ratios=[24, 1], figure=fig, wspace=0.08, hspace=0.6)
    return plt, fig, fig.add_subplot(gs[:, 0]), [fig.add_subplot(gs[i, 1]) for i in range(ncb)]


def reward_heatmap(trainer: Any, level: int, rec: dict[str, np.ndarray], r_int: np.ndarray, path: Path,
                   title: str, attribute: str = "from", tile: int = 24) -> dict[str, Any]:
    """Fig. 5.6/5.7: per-cell intrinsic reward per episode in three colour channels."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    s, img = _level(trainer, level, tile)
    W, H = s.grid.shape
    where = rec["pos"] if attribute == "from" else rec["next_pos"]
    episodes = rec["live"].shape[1]
    heat = np.zeros((W, H, 3))
    live, a = rec["live"], rec["action"]
    r = np.where(live, r_int, 0.0)
    for ch, (_, idx, _) in enumerate(CHANNELS):
        m = live & np.isin(a, idx)
        np.add.at(heat[..., ch], (where[..., 0][m], where[..., 1][m]), r[m])
    heat /= episodes
    vmax = float(heat.max()) if heat.max() > 0 else 1.0
    rgb = np.zeros((W, H, 3))
    for ch, (_, _, colour) in enumerate(CHANNELS):
        rgb += heat[..., ch : ch + 1] / vmax * np.asarray(colour)
    xs, ys = _crop(s.grid)
    base = img * 0.4
    comp = np.clip(base + _cells_to_pixels(rgb, tile), 0, 1)
    comp = comp[ys.start * tile : ys.stop * tile, xs.start * tile : xs.stop * tile]
    plt, fig, ax, caxes = _figure((xs.stop - xs.start, ys.stop - ys.start), tile, 3)
    ax.imshow(comp, interpolation="nearest")
    _mark_cells(ax, s, xs, ys, tile)
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    where_txt = "the cell acted from" if attribute == "from" else "the cell reached"
    ax.set_xlabel(f"intrinsic reward per episode at {where_txt} (sum over {episodes} episodes / {episodes})\n"
                  "A start, G goal, D door, K key, B ball, X box", fontsize=7)
    norm = Normalize(0, vmax)
    for cax, (label, _, colour) in zip(caxes, CHANNELS):
        cmap = LinearSegmentedColormap.from_list(label, [(0, 0, 0), colour])
        cb = fig.colorbar(ScalarMappable(norm, cmap), cax=cax)
        cb.set_label(label, fontsize=7)
        cb.ax.tick_params(labelsize=6)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return {"scale": "per-episode sum at cell", "vmax": vmax, "attribute": attribute,
            "per_channel_total": {label: float(heat[..., i].sum()) for i, (label, _, _) in enumerate(CHANNELS)}}


def visits_heatmap(trainer: Any, level: int, rec: dict[str, np.ndarray], path: Path, title: str,
                   tile: int = 24) -> np.ndarray:
    """Fig. 5.9: visits per cell over all episodes (first state of each episode included)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LogNorm

    plt = pyplot()
    s, img = _level(trainer, level, tile)
    W, H = s.grid.shape
    counts = np.zeros((W, H), np.int64)
    live = rec["live"]
    first = rec["pos"][0]
    np.add.at(counts, (first[:, 0], first[:, 1]), 1)
    np.add.at(counts, (rec["next_pos"][..., 0][live], rec["next_pos"][..., 1][live]), 1)
    xs, ys = _crop(s.grid)
    norm = LogNorm(1, max(2, int(counts.max())))
    cmap = plt.get_cmap("inferno")
    colours = cmap(norm(np.maximum(counts, 1)))[..., :3]
    alpha = (counts > 0)[..., None] * 0.9
    base = img * 0.45
    comp = base * (1 - _cells_to_pixels(alpha, tile)) + _cells_to_pixels(colours * alpha, tile)
    comp = comp[ys.start * tile : ys.stop * tile, xs.start * tile : xs.stop * tile]
    plt, fig, ax, (cax,) = _figure((xs.stop - xs.start, ys.stop - ys.start), tile, 1)
    ax.imshow(np.clip(comp, 0, 1), interpolation="nearest")
    _mark_cells(ax, s, xs, ys, tile)
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(f"visits per cell over {live.shape[1]} episodes (log scale)\n"
                  "A start, G goal, D door, K key, B ball, X box", fontsize=7)
    cb = fig.colorbar(ScalarMappable(norm, cmap), cax=cax)
    cb.set_label("visits", fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return counts


def door_depth(grid: np.ndarray, start: Sequence[int]) -> np.ndarray:
    """``[W, H]`` the fewest doors crossed on a path from ``start`` to each cell (-1: a wall, or not
    reachable through non-wall cells). In a chain of rooms such as MultiRoom's this is the room's
    index along the chain: 0 for the start room, k for room k and for the door that leads into it."""
    from collections import deque

    from jaxrl_gen.envs.minigrid import engine as E

    t = grid & 15
    W, H = t.shape
    depth = np.full((W, H), -1, np.int64)
    x0, y0 = int(start[0]), int(start[1])
    depth[x0, y0] = 0
    todo = deque([(x0, y0)])
    while todo:  # 0-1 breadth-first search: stepping onto a door costs 1, any other open cell 0
        x, y = todo.popleft()
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if not (0 <= nx < W and 0 <= ny < H) or t[nx, ny] == E.WALL:
                continue
            d = depth[x, y] + int(t[nx, ny] == E.DOOR)
            if depth[nx, ny] < 0 or d < depth[nx, ny]:
                depth[nx, ny] = d
                (todo.append if d > depth[x, y] else todo.appendleft)((nx, ny))
    return depth


def rooms_reached(depth: np.ndarray, rec: dict[str, np.ndarray]) -> np.ndarray:
    """``[E]`` per episode: 1 + the largest door depth among the cells it occupied (first included),
    i.e. the furthest room reached in a chain of rooms (thesis Fig. 5.9's reading)."""
    live = rec["live"]
    d = np.where(live, depth[rec["next_pos"][..., 0], rec["next_pos"][..., 1]], 0)
    first = depth[rec["pos"][0][:, 0], rec["pos"][0][:, 1]]
    return np.maximum(d.max(0), first) + 1
