"""Breadth-first search over a level's layout in NumPy: solvability checks and scripted play.

Independent of the JAX step functions on purpose: tests use it to check that every level can be
solved and that following its path earns the reward; the gallery uses it to record episodes.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from jaxrl_gen.envs.procgen import themes as th

#: Procgen action ids for a (row, col) move: UP, DOWN, LEFT, RIGHT.
MOVE_ACTIONS = {(-1, 0): 5, (1, 0): 3, (0, -1): 1, (0, 1): 7}


def bfs_path(passable: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> list[tuple[int, int]] | None:
    """Shortest 4-connected path of cells from ``start`` to ``goal`` (inclusive), or None."""
    passable = np.asarray(passable, bool)
    start, goal = tuple(int(v) for v in start), tuple(int(v) for v in goal)
    prev = {start: None}
    queue = deque([start])
    while queue:
        cell = queue.popleft()
        if cell == goal:
            path = []
            while cell is not None:
                path.append(cell)
                cell = prev[cell]
            return path[::-1]
        for dr, dc in MOVE_ACTIONS:
            n = (cell[0] + dr, cell[1] + dc)
            if 0 <= n[0] < passable.shape[0] and 0 <= n[1] < passable.shape[1] and passable[n] and n not in prev:
                prev[n] = cell
                queue.append(n)
    return None


def reachable(passable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Cells reachable from ``start`` through ``passable`` cells."""
    passable = np.asarray(passable, bool)
    seen = np.zeros_like(passable)
    seen[tuple(start)] = True
    queue = deque([tuple(int(v) for v in start)])
    while queue:
        r, c = queue.popleft()
        for dr, dc in MOVE_ACTIONS:
            n = (r + dr, c + dc)
            if 0 <= n[0] < passable.shape[0] and 0 <= n[1] < passable.shape[1] and passable[n] and not seen[n]:
                seen[n] = True
                queue.append(n)
    return seen


def path_actions(path: list[tuple[int, int]]) -> list[int]:
    """Procgen actions that walk along ``path``."""
    return [MOVE_ACTIONS[(b[0] - a[0], b[1] - a[1])] for a, b in zip(path[:-1], path[1:])]


def heist_plan(tiles: np.ndarray, start: tuple[int, int], num_keys: int) -> list[int] | None:
    """Actions that collect keys 0..num_keys-1 in order, then reach the gem (None if impossible)."""
    tiles = np.asarray(tiles)
    pos, actions = tuple(int(v) for v in start), []
    opened: set[int] = set()
    targets = [th.KEY0 + k for k in range(num_keys)] + [th.GOAL]
    for target in targets:
        cell = np.argwhere(tiles == target)
        if len(cell) != 1:
            return None
        blocked = (tiles == th.WALL) | np.isin(tiles, [th.LOCK0 + k for k in range(3) if k not in opened])
        path = bfs_path(~blocked, pos, tuple(cell[0]))
        if path is None:
            return None
        actions += path_actions(path)
        pos = path[-1]
        if target != th.GOAL:
            opened.add(target - th.KEY0)
    return actions
