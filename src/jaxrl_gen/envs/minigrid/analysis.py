"""NumPy analysis of levels (ours or Farama's, both as packed ``[W, H]`` grids): shortest paths,
solvability and the generator statistics compared in ``experiments/minigrid_parity.py``."""

from __future__ import annotations

from collections import deque

import numpy as np

from jaxrl_gen.envs.minigrid import engine as E

_MOVES = ((1, 0), (0, 1), (-1, 0), (0, -1))


def bfs(passable: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Cell distances from ``start`` over ``passable`` cells (-1 = unreachable)."""
    w, h = passable.shape
    dist = np.full((w, h), -1, np.int32)
    dist[start] = 0
    q = deque([start])
    while q:
        x, y = q.popleft()
        for dx, dy in _MOVES:
            nx, ny = x + dx, y + dy
            if 0 <= nx < w and 0 <= ny < h and dist[nx, ny] < 0 and passable[nx, ny]:
                dist[nx, ny] = dist[x, y] + 1
                q.append((nx, ny))
    return dist


def goal_mask(grid: np.ndarray, target: int) -> np.ndarray:
    """Cells holding the goal (MultiRoom) or the target object (KeyCorridor, ObstructedMaze)."""
    return (grid == target) if target else ((grid & 15) == E.GOAL)


def path_length(grid: np.ndarray, pos: tuple[int, int], target: int = 0) -> int:
    """BFS-optimal number of moves from the agent to the goal/target cell, with every door and
    object passable (walls are not); -1 if there is no such path."""
    t = grid & 15
    dist = bfs(t != E.WALL, tuple(pos))
    d = dist[goal_mask(grid, target)]
    d = d[d >= 0]
    return int(d.min()) if d.size else -1


def solvable(grid: np.ndarray, pos: tuple[int, int], target: int = 0, carrying: int = 0) -> bool:
    """Whether the goal/target can be reached: locked doors open once a key of their colour (loose
    or inside a box) is reachable; movable objects are treated as passable (they can be picked up
    and put down elsewhere)."""
    t, col, st = grid & 15, (grid >> 4) & 7, (grid >> 7) & 3
    inner_t, inner_c = (grid >> 9) & 15, (grid >> 13) & 7
    keys = set()
    if carrying and (carrying & 15) == E.KEY:
        keys.add((carrying >> 4) & 7)
    while True:
        locked = (t == E.DOOR) & (st == E.LOCKED) & ~np.isin(col, list(keys))
        dist = bfs((t != E.WALL) & ~locked, tuple(pos))
        reach = dist >= 0
        new = set(col[reach & (t == E.KEY)].tolist()) | set(inner_c[reach & (t == E.BOX) & (inner_t == E.KEY)].tolist())
        if new <= keys:
            return bool(np.any(reach & goal_mask(grid, target)))
        keys |= new


def level_stats(grid: np.ndarray, pos: tuple[int, int], target: int = 0) -> dict[str, float]:
    """Counts that describe one level (object counts, doors by state and colour, path length)."""
    t, col, st = grid & 15, (grid >> 4) & 7, (grid >> 7) & 3
    doors = t == E.DOOR
    out = {
        "walls": int((t == E.WALL).sum()),
        "empty": int((t == E.EMPTY).sum()),
        "doors": int(doors.sum()),
        "doors_closed": int((doors & (st == E.CLOSED)).sum()),
        "doors_locked": int((doors & (st == E.LOCKED)).sum()),
        "doors_open": int((doors & (st == E.OPEN)).sum()),
        "keys": int((t == E.KEY).sum()),
        "balls": int((t == E.BALL).sum()),
        "boxes": int((t == E.BOX).sum()),
        "boxes_with_key": int(((t == E.BOX) & (((grid >> 9) & 15) == E.KEY)).sum()),
        "goals": int((t == E.GOAL).sum()),
        "path_length": path_length(grid, pos, target),
        "solvable": float(solvable(grid, pos, target)),
    }
    for c, name in enumerate(["red", "green", "blue", "purple", "yellow", "grey"]):
        out[f"door_color_{name}"] = int((doors & (col == c)).sum())
    return out
