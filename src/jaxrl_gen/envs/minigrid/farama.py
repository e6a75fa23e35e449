"""Bridge to Farama ``minigrid`` (the reference implementation), for parity tests and statistics.

Imports ``minigrid`` lazily: it is a dev dependency. ``state_from_farama`` copies a Farama level
(grid, agent, carried object) into our state; ``grid_from_state`` goes the other way.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.minigrid import engine as E


def farama_spec(task: str) -> tuple[Any, dict[str, Any]]:
    """The Farama class and kwargs of one of our task ids (RIDE's MultiRoom sizes included)."""
    from minigrid import envs as fe

    multi = {
        "N2-S4": (2, 4), "N4-S5": (6, 5), "N6": (6, 10), "N7-S4": (7, 4), "N7-S8": (7, 8),
        "N10-S4": (10, 4), "N10-S6": (10, 6), "N10-S10": (10, 10), "N12-S10": (12, 10),
    }
    short = task.removeprefix("MiniGrid-").removesuffix("-v0")
    if short.startswith("MultiRoomNoisyTV-"):
        n, s = multi[short.removeprefix("MultiRoomNoisyTV-")]
        return noisy_tv_class(), {"minNumRooms": n, "maxNumRooms": n, "maxRoomSize": s}
    if short.startswith("MultiRoom-"):
        n, s = multi[short.removeprefix("MultiRoom-")]
        return fe.MultiRoomEnv, {"minNumRooms": n, "maxNumRooms": n, "maxRoomSize": s}
    if short.startswith("KeyCorridor"):
        s, r = int(short[len("KeyCorridorS")]), int(short[-1])
        return fe.KeyCorridorEnv, {"room_size": s, "num_rows": r}
    om = {
        "1Dl": (fe.ObstructedMaze_1Dlhb, {"key_in_box": False, "blocked": False}),
        "1Dlh": (fe.ObstructedMaze_1Dlhb, {"key_in_box": True, "blocked": False}),
        "1Dlhb": (fe.ObstructedMaze_1Dlhb, {}),
        "2Dl": (fe.ObstructedMaze_Full, dict(agent_room=(2, 1), key_in_box=False, blocked=False, num_quarters=1, num_rooms_visited=4)),
        "2Dlh": (fe.ObstructedMaze_Full, dict(agent_room=(2, 1), key_in_box=True, blocked=False, num_quarters=1, num_rooms_visited=4)),
        "2Dlhb": (fe.ObstructedMaze_Full, dict(agent_room=(2, 1), key_in_box=True, blocked=True, num_quarters=1, num_rooms_visited=4)),
        "1Q": (fe.ObstructedMaze_Full, dict(agent_room=(1, 1), key_in_box=True, blocked=True, num_quarters=1, num_rooms_visited=5)),
        "2Q": (fe.ObstructedMaze_Full, dict(agent_room=(2, 1), key_in_box=True, blocked=True, num_quarters=2, num_rooms_visited=11)),
        "Full": (fe.ObstructedMaze_Full, {}),
    }
    if short.startswith("ObstructedMaze-"):
        return om[short.removeprefix("ObstructedMaze-")]
    raise KeyError(task)


_NOISY: list[Any] = []


def noisy_tv_class() -> Any:
    """RIDE's ``MultiRoomNoisyTVEnv`` on top of Farama's MultiRoom (gymnasium API).

    Generation follows RIDE's fork: a ball of random colour is placed in the first room right
    after its walls are drawn, before the agent. ``drop`` recolours the ball; the colour is
    ``next_tv_color`` if set (to replay our env's choice), else drawn from the env's RNG.
    """
    if _NOISY:
        return _NOISY[0]
    from minigrid.core.constants import COLOR_NAMES
    from minigrid.core.grid import Grid
    from minigrid.core.world_object import Ball, Door, Goal, Wall
    from minigrid.envs import MultiRoomEnv

    class MultiRoomNoisyTVEnv(MultiRoomEnv):
        next_tv_color: str | None = None

        def _gen_grid(self, width, height):
            room_list: list[Any] = []
            while len(room_list) < self.minNumRooms:
                cur: list[Any] = []
                entry = (self._rand_int(0, width - 2), self._rand_int(0, width - 2))
                self._placeRoom(self.minNumRooms, roomList=cur, minSz=4, maxSz=self.maxRoomSize,
                                entryDoorWall=2, entryDoorPos=entry)
                if len(cur) > len(room_list):
                    room_list = cur
            self.rooms = room_list
            self.grid = Grid(width, height)
            prev = None
            for idx, room in enumerate(room_list):
                (tx, ty), (sx, sy) = room.top, room.size
                for i in range(sx):
                    self.grid.set(tx + i, ty, Wall())
                    self.grid.set(tx + i, ty + sy - 1, Wall())
                for j in range(sy):
                    self.grid.set(tx, ty + j, Wall())
                    self.grid.set(tx + sx - 1, ty + j, Wall())
                if idx == 0:
                    self.noisy_tv = Ball(self._rand_elem(COLOR_NAMES))
                    self.place_obj(self.noisy_tv, top=room.top, size=room.size, max_tries=100)
                else:
                    colors = sorted(set(COLOR_NAMES) - ({prev} if prev else set()))
                    prev = self._rand_elem(colors)
                    self.grid.set(*room.entryDoorPos, Door(prev))
            self.place_agent(room_list[0].top, room_list[0].size)
            self.goal_pos = self.place_obj(Goal(), room_list[-1].top, room_list[-1].size)
            self.mission = "traverse the rooms to get to the goal"

        def step(self, action):
            if action == self.actions.drop:
                self.step_count += 1
                color = self.next_tv_color or self._rand_elem(COLOR_NAMES)
                self.noisy_tv.color = color
                truncated = self.step_count >= self.max_steps
                return self.gen_obs(), 0, False, truncated, {}
            return super().step(action)

    _NOISY.append(MultiRoomNoisyTVEnv)
    return MultiRoomNoisyTVEnv


def make_farama(task: str, **kwargs: Any) -> Any:
    cls, kw = farama_spec(task)
    return cls(**kw, **kwargs)


def obj_code(obj: Any) -> int:
    """Packed code of a Farama ``WorldObj`` (or ``None`` -> empty)."""
    if obj is None:
        return E.EMPTY
    t, c, s = obj.encode()
    code = E.pack(int(t), int(c), int(s))
    inner = getattr(obj, "contains", None)
    if obj.type == "box" and inner is not None:
        it, ic, _ = inner.encode()
        code |= (int(it) << 9) | (int(ic) << 13)
    return int(code)


def grid_codes(fenv: Any) -> np.ndarray:
    """``[W, H]`` packed codes of a Farama env's grid."""
    g = fenv.grid
    out = np.zeros((g.width, g.height), np.int32)
    for x in range(g.width):
        for y in range(g.height):
            out[x, y] = obj_code(g.get(x, y))
    return out


def target_code(fenv: Any) -> int:
    obj = getattr(fenv, "obj", None)
    return obj_code(obj) if obj is not None and fenv.grid is not None and _on_grid(fenv, obj) else 0


def _on_grid(fenv: Any, obj: Any) -> bool:
    return any(c is obj for c in fenv.grid.grid) or fenv.carrying is obj


def state_from_farama(fenv: Any, level: int = 0) -> E.MiniGridState:
    """Our state for the current Farama level (after ``reset``)."""
    fenv = fenv.unwrapped
    tv = getattr(fenv, "noisy_tv", None)
    tv_pos = tuple(int(v) for v in tv.cur_pos) if tv is not None and tv.cur_pos is not None else (0, 0)
    return E.MiniGridState(
        time=jnp.asarray(fenv.step_count, jnp.int32), level=jnp.asarray(level, jnp.int32),
        grid=jnp.asarray(grid_codes(fenv)), pos=jnp.asarray(np.asarray(fenv.agent_pos, np.int32)),
        dir=jnp.asarray(int(fenv.agent_dir), jnp.int32),
        carrying=jnp.asarray(obj_code(fenv.carrying) if fenv.carrying is not None else 0, jnp.int32),
        target=jnp.asarray(target_code(fenv), jnp.int32), tv_pos=jnp.asarray(tv_pos, jnp.int32),
    )


def farama_state_arrays(fenv: Any) -> dict[str, np.ndarray]:
    """Farama's state in our packed form (for step-by-step comparison)."""
    fenv = fenv.unwrapped
    return {
        "grid": grid_codes(fenv),
        "pos": np.asarray(fenv.agent_pos, np.int32),
        "dir": np.int32(fenv.agent_dir),
        "carrying": np.int32(obj_code(fenv.carrying) if fenv.carrying is not None else 0),
    }
