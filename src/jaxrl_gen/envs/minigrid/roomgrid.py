"""MiniGrid's ``RoomGrid`` layout in JAX, and the tasks built on it: KeyCorridor, ObstructedMaze.

A ``num_cols x num_rows`` grid of ``room_size`` rooms sharing walls. Every wall between two rooms
has one door position drawn when the level starts (``RoomGrid._gen_grid``); doors, removed walls
and objects are then added by the task. Objects go on a uniformly random empty cell of their room
that is not within Manhattan distance 1 of the *default* agent position (``reject_next_to``,
evaluated before the agent is placed, exactly as in MiniGrid).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.minigrid import engine as E
from jaxrl_gen.envs.minigrid import gen as G


class RoomGridLayout:
    """Static geometry of a room grid plus its per-level random door positions."""

    def __init__(self, room_size: int, num_rows: int, num_cols: int):
        self.rs, self.rows, self.cols = room_size, num_rows, num_cols
        self.width = (room_size - 1) * num_cols + 1
        self.height = (room_size - 1) * num_rows + 1
        self.default_agent = ((num_cols // 2) * (room_size - 1) + room_size // 2,
                              (num_rows // 2) * (room_size - 1) + room_size // 2)

    def walls(self) -> jax.Array:
        x, y = np.meshgrid(np.arange(self.width), np.arange(self.height), indexing="ij")
        wall = (x % (self.rs - 1) == 0) | (y % (self.rs - 1) == 0)
        return jnp.asarray(np.where(wall, E.WALL_CODE, E.EMPTY), jnp.int32)

    def sample_doors(self, rng: G.Draws) -> tuple[jax.Array, jax.Array]:
        """Door offsets: ``right[i, j]`` (y of the door on room (i, j)'s east wall) and ``down[i, j]``
        (x of the door on its south wall), each uniform over the wall's inner cells."""
        s = self.rs - 1
        j = jnp.arange(self.rows)[None, :]
        i = jnp.arange(self.cols)[:, None]
        right = j * s + rng.int(1, s, (self.cols, self.rows))
        down = i * s + rng.int(1, s, (self.cols, self.rows))
        return right, down

    def door_pos(self, doors: tuple[jax.Array, jax.Array], i: int, j: int, k: int) -> jax.Array:
        """Position of the door on wall ``k`` (0 east, 1 south, 2 west, 3 north) of room (i, j)."""
        right, down = doors
        s = self.rs - 1
        if k == 0:
            return jnp.stack([jnp.int32((i + 1) * s), right[i, j]])
        if k == 1:
            return jnp.stack([down[i, j], jnp.int32((j + 1) * s)])
        if k == 2:
            return self.door_pos(doors, i - 1, j, 0)
        return self.door_pos(doors, i, j - 1, 1)

    def room_mask(self, i: jax.Array | int, j: jax.Array | int) -> jax.Array:
        """Cells of room (i, j) including its walls (MiniGrid's ``room.top, room.size``)."""
        x, y = G.coords(self.width, self.height)
        s = self.rs - 1
        top = jnp.stack([jnp.asarray(i) * s, jnp.asarray(j) * s])
        return G.in_rect(x, y, top, jnp.array([self.rs, self.rs]))

    def not_next_to_agent(self) -> jax.Array:
        x, y = G.coords(self.width, self.height)
        ax, ay = self.default_agent
        return jnp.abs(x - ax) + jnp.abs(y - ay) >= 2

    def place_in_room(self, word: jax.Array, grid: jax.Array, i, j, code, exclude: jax.Array | None = None):
        """``RoomGrid.place_in_room``; ``exclude`` removes further cells from the choice."""
        allowed = self.room_mask(i, j) & self.not_next_to_agent()
        if exclude is not None:
            allowed = allowed & ~exclude
        return G.place_obj(word, grid, allowed, code)


class KeyCorridor(E.MiniGridEnv):
    """``KeyCorridorS{room_size}R{num_rows}``: find the key, open the locked room, pick up the ball.

    The middle column is a hallway; a locked door on a random row of the right column hides a ball
    of random colour; its key (same colour as the door) is in a random room of the left column;
    the agent starts in the middle of the hallway; ``connect_all`` then adds closed doors of random
    colours between random unlocked neighbours until every room is reachable. Success (reward
    ``1 - 0.9 t / T``) is picking up the ball. ``max_steps = 30 * room_size ** 2``.
    """

    name = "keycorridor"

    def __init__(self, room_size: int = 3, num_rows: int = 3, max_steps: int | None = None):
        if room_size < 3 or num_rows < 1:
            raise ValueError(f"KeyCorridor needs room_size >= 3 and num_rows >= 1, got {room_size}, {num_rows}")
        self.layout = RoomGridLayout(room_size, num_rows, 3)
        super().__init__(self.layout.width, self.layout.height, 30 * room_size**2 if max_steps is None else max_steps)
        self.room_size, self.num_rows = room_size, num_rows
        self.name = f"KeyCorridorS{room_size}R{num_rows}"
        # walls between neighbouring rooms: (room a, room b, wall index from a); rooms are i + 3 j
        self.edges = [((i, j), (i + 1, j), 0) for j in range(num_rows) for i in range(2)]
        self.edges += [((i, j), (i, j + 1), 1) for j in range(num_rows - 1) for i in range(3)]
        s = room_size - 1
        self._hallway = np.zeros((self.width, self.height), bool)
        for j in range(1, num_rows):  # remove_wall(1, j, 3)
            self._hallway[s + 1: 2 * s, j * s] = True

    def generate(self, key):
        L, R, s = self.layout, self.num_rows, self.room_size - 1
        rng = G.Draws(key, 2 * 3 * R + 8 + 2 * len(self.edges))
        doors = L.sample_doors(rng)
        grid = L.walls()
        # the middle column becomes a hallway
        grid = jnp.where(jnp.asarray(self._hallway), E.EMPTY, grid)
        room_idx = rng.int(0, R)
        lock_color = rng.int(0, E.NUM_COLORS)
        lock_pos = jnp.stack([jnp.int32(2 * s), doors[0][1, room_idx]])
        grid = grid.at[lock_pos[0], lock_pos[1]].set(E.door(lock_color, E.LOCKED))
        ball = E.pack(E.BALL, rng.int(0, E.NUM_COLORS))
        grid, _ = L.place_in_room(rng.word(), grid, 2, room_idx, ball)
        key_row = rng.int(0, R)
        grid, _ = L.place_in_room(rng.word(), grid, 0, key_row, E.pack(E.KEY, lock_color))
        pos, direction = G.place_agent(rng.word((2,)), grid, L.room_mask(1, R // 2), front_check=True)
        grid = self._connect_all(rng, grid, doors, room_idx)
        return {"grid": grid, "pos": pos, "dir": direction, "target": ball}

    def _connect_all(self, rng, grid, doors, room_idx):
        """``RoomGrid.connect_all``: while some room is unreachable, add a closed door of random
        colour on a uniformly random wall that has none and touches no locked room.

        Drawing valid walls uniformly one at a time, without replacement, is taking them in a
        uniformly random order; the loop stops at the shortest prefix of that order that connects
        every room. Each room's "time of connection" is a minimax path length over the room graph
        (wall weight = its rank in the order; hallway and locked door weight 0), so the prefix is
        the largest of these times; the walls ranked up to it get doors.
        """
        R, L = self.num_rows, self.layout
        n_rooms, n_edges = 3 * R, len(self.edges)
        ea = np.array([a[0] + 3 * a[1] for a, _, _ in self.edges])
        eb = np.array([b[0] + 3 * b[1] for _, b, _ in self.edges])
        epos = jnp.stack([L.door_pos(doors, a[0], a[1], k) for a, _, k in self.edges])
        hallway = jnp.asarray(np.array([a[0] == 1 and k == 1 for a, _, k in self.edges]))
        locked_room = 2 + 3 * room_idx
        lock_edge = (jnp.asarray(ea) == 1 + 3 * room_idx) & (jnp.asarray(eb) == locked_room)
        valid = ~hallway & ~lock_edge & (jnp.asarray(ea) != locked_room) & (jnp.asarray(eb) != locked_room)
        u = jnp.where(valid, rng.word((n_edges,)), jnp.iinfo(jnp.int32).max)
        # 1 = first wall drawn (pairwise comparisons: cheaper than sorting under vmap)
        idx = jnp.arange(n_edges)
        before = (u[None, :] < u[:, None]) | ((u[None, :] == u[:, None]) & (idx[None, :] < idx[:, None]))
        rank = jnp.sum(before, 1) + 1
        big = n_edges + 1
        weight = jnp.where(hallway | lock_edge, 0, jnp.where(valid, rank, big))
        t = jnp.full(n_rooms, big).at[1 + 3 * (R // 2)].set(0)
        for _ in range(n_rooms - 1):
            via_a = jnp.maximum(t[eb], weight)  # reach a through b
            via_b = jnp.maximum(t[ea], weight)
            t = t.at[ea].min(via_a).at[eb].min(via_b)
        stop = jnp.max(t)
        colors = rng.int(0, E.NUM_COLORS, (n_edges,))
        add = valid & (rank <= stop)
        cur = grid[epos[:, 0], epos[:, 1]]
        return grid.at[epos[:, 0], epos[:, 1]].set(jnp.where(add, E.door(colors, E.CLOSED), cur))


class ObstructedMaze(E.MiniGridEnv):
    """``ObstructedMaze-*``: a blue ball behind locked doors whose keys may hide in grey boxes and
    whose doors may be blocked by green balls. Success is picking up the blue ball;
    ``max_steps = 4 * num_rooms_visited * 36``.

    ``quarters = 0`` is the 1x2-room ``1D*`` layout; otherwise the 3x3 ``Full`` layout with that many
    quarters opened (``2D*``: 1 quarter with the agent in room (2, 1); ``1Q``: agent in the middle;
    ``2Q``: 2 quarters; ``Full``: 4). Door colours are a random permutation of the 6 colours.

    One deliberate difference from MiniGrid's v0 generator: there the blocking ball of a side room's
    second locked door is written over whatever lies in front of that door, and can destroy the box
    (or key) of the first door, leaving some levels unsolvable. We keep that cell free when placing
    the first key (see the generator statistics report for how often v0 clashes).
    """

    name = "obstructedmaze"
    SIDE_ROOMS = ((2, 1), (1, 2), (0, 1), (1, 0))
    CORNERS = ((2, 0), (2, 2), (0, 2), (0, 0))

    def __init__(self, quarters: int = 0, key_in_box: bool = True, blocked: bool = True,
                 agent_room: tuple[int, int] | list[int] = (2, 1), num_rooms_visited: int = 2,
                 max_steps: int | None = None):
        if not 0 <= quarters <= 4:
            raise ValueError(f"ObstructedMaze quarters must be in 0..4, got {quarters}")
        self.quarters, self.key_in_box, self.blocked = quarters, key_in_box, blocked
        self.agent_room = tuple(agent_room)
        self.layout = RoomGridLayout(6, 1, 2) if quarters == 0 else RoomGridLayout(6, 3, 3)
        super().__init__(self.layout.width, self.layout.height,
                         4 * num_rooms_visited * 36 if max_steps is None else max_steps)
        kind = "1D" if quarters == 0 else ("2D" if quarters == 1 and self.agent_room != (1, 1) else "")
        if kind:
            self.name = f"ObstructedMaze-{kind}l{'h' if key_in_box else ''}{'b' if blocked else ''}"
        else:
            self.name = {1: "ObstructedMaze-1Q", 2: "ObstructedMaze-2Q", 4: "ObstructedMaze-Full"}.get(quarters, f"ObstructedMaze-{quarters}Q")

    def _key_obj(self, color: jax.Array) -> jax.Array:
        if self.key_in_box:
            return E.pack(E.BOX, E.GREY, 0, E.KEY, color)
        return E.pack(E.KEY, color)

    def _locked_door(self, word, grid, doors, room, k, color, clear_next=None):
        """ObstructedMaze's ``add_door(locked=True)``: door, blocking ball, key (maybe boxed)."""
        L = self.layout
        p = L.door_pos(doors, room[0], room[1], k)
        grid = grid.at[p[0], p[1]].set(E.door(color, E.LOCKED))
        if self.blocked:
            vec = E.DIR_TO_VEC[k]
            grid = grid.at[p[0] - vec[0], p[1] - vec[1]].set(E.pack(E.BALL, E.GREEN))
        exclude = None
        if clear_next is not None:
            x, y = G.coords(L.width, L.height)
            exclude = (x == clear_next[0]) & (y == clear_next[1])
        grid, _ = L.place_in_room(word, grid, room[0], room[1], self._key_obj(color), exclude)
        return grid

    def generate(self, key):
        L = self.layout
        rng = G.Draws(key, 2 * L.rows * L.cols + E.NUM_COLORS + 2 * max(self.quarters, 1) + 5)
        doors = L.sample_doors(rng)
        grid = L.walls()
        dc = G.permutation(rng, E.NUM_COLORS)
        target = E.pack(E.BALL, E.BLUE)
        if self.quarters == 0:
            grid = self._locked_door(rng.word(), grid, doors, (0, 0), 0, dc[0])
            grid, _ = L.place_in_room(rng.word(), grid, 1, 0, target)
            pos, direction = G.place_agent(rng.word((2,)), grid, L.room_mask(0, 0), front_check=True)
            return {"grid": grid, "pos": pos, "dir": direction, "target": target}
        for i in range(self.quarters):
            side = self.SIDE_ROOMS[i]
            p = L.door_pos(doors, 1, 1, i)
            grid = grid.at[p[0], p[1]].set(E.door(dc[i], E.CLOSED))
            k_a, k_b = (i - 1) % 4, (i + 1) % 4
            clear = None
            if self.blocked:  # where the second door's blocking ball will go
                q = L.door_pos(doors, side[0], side[1], k_b)
                clear = q - jnp.asarray(E.DIR_TO_VEC[k_b])
            grid = self._locked_door(rng.word(), grid, doors, side, k_a, dc[(i - 1) % 6], clear)
            grid = self._locked_door(rng.word(), grid, doors, side, k_b, dc[(i + 1) % 6])
        corners = jnp.array(self.CORNERS[: self.quarters])
        c = corners[rng.int(0, self.quarters)]
        grid, _ = L.place_in_room(rng.word(), grid, c[0], c[1], target)
        pos, direction = G.place_agent(rng.word((2,)), grid, L.room_mask(*self.agent_room), front_check=True)
        return {"grid": grid, "pos": pos, "dir": direction, "target": target}
