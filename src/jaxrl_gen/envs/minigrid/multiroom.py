"""MultiRoom-N*-S* and RIDE's MultiRoomNoisyTV (``minigrid/envs/multiroom.py``, RIDE's fork).

Generation follows ``MultiRoomEnv._gen_grid`` draw for draw in distribution: a chain of rooms is
grown from a random entry position; each next room gets up to 8 tries (exit wall, door position,
size, offset) and must stay in the 25x25 grid and not overlap earlier rooms (MiniGrid's exact,
asymmetric test); a chain shorter than ``num_rooms`` is thrown away and regrown. Here that
rejection is one bounded ``lax.while_loop`` (one try per iteration); should the cap ever be hit
the longest chain is kept, as MiniGrid does, so the level is still solvable. Doors are closed,
each a different colour from the previous one; the agent starts anywhere in room 0 facing a random
direction and the green goal is anywhere in the last room.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxrl_gen.envs.minigrid import engine as E
from jaxrl_gen.envs.minigrid import gen as G

#: while-loop iterations before giving up (then the longest chain is kept, as MiniGrid does)
MAX_ITERS = 20000


def _hash(x: jax.Array) -> jax.Array:
    """A cheap 32-bit integer hash (lowbias32): the per-try random numbers of the chain sampler."""
    x = x ^ (x >> 16)
    x = x * jnp.uint32(0x7FEB352D)
    x = x ^ (x >> 15)
    x = x * jnp.uint32(0x846CA68B)
    return x ^ (x >> 16)


def room_chain(key: jax.Array, num_rooms: int, max_size: int, width: int, height: int, lanes: int = 8,
               tries_per_iter: int = 1) -> dict[str, jax.Array]:
    """Rooms ``top [N, 2]``, ``size [N, 2]``, ``entry [N, 2]`` (door into room r) and their count.

    MiniGrid grows chain attempts one after another until one reaches ``num_rooms`` rooms; an
    attempt ends when its first room falls outside the grid or a later room fails all 8 of its
    tries. Here ``lanes`` attempts run side by side: attempt number ``m`` of lane ``p`` has global
    index ``g = m * lanes + p``, and the result is the successful attempt of lowest ``g``, taken only
    once every attempt before it has failed. The random numbers of try ``j`` of room ``k`` of
    attempt ``g`` are a hash of ``(seed, g, k, j)``, so the layout is the same whatever ``lanes``
    and ``tries_per_iter`` (how many of a room's 8 tries one loop iteration evaluates side by side:
    1 does the least work, 8 the fewest iterations, which is what a GPU's serial loop pays for);
    both are speed settings only (unless ``MAX_ITERS`` is reached). The attempts are i.i.d., so
    this is the first success of MiniGrid's sequential loop in distribution. Rooms are packed
    ``tx | ty << 5 | sx << 10 | sy << 15 | entry_wall << 20`` and doors ``x | y << 5``.
    """
    if 8 % tries_per_iter:
        raise ValueError(f"tries_per_iter must divide 8 (one of 1, 2, 4, 8), got {tries_per_iter}")
    n, P, J = num_rooms, lanes, tries_per_iter
    seed = jax.random.bits(key, (), jnp.uint32)
    lane = jnp.arange(P, dtype=jnp.int32)
    big = jnp.int32(2**30)
    slots = jnp.arange(n, dtype=jnp.int32)[None, :]
    f5 = lambda v, sh: (v >> sh) & 31
    # per-lane values against [P, J] try values (J == 1: plain [P] arrays, ~8% less time per
    # iteration on the CPU than [P, 1] ones)
    E2 = (lambda a: a[:, None]) if J > 1 else (lambda a: a)
    E1 = lambda a: a[:, None]

    def cond(c):
        gstar = jnp.min(jnp.where(c["succ"] >= 0, c["succ"] * P + lane, big))
        settled = jnp.all((c["succ"] >= 0) | (c["att"] * P + lane > gstar))
        return ~((gstar < big) & settled) & (c["it"] < MAX_ITERS)

    def body(c):
        live, k = c["succ"] < 0, c["k"]
        first = k == 0
        j = E2(c["tries"]) + (jnp.arange(J, dtype=jnp.int32)[None, :] if J > 1 else 0)  # try numbers
        g = (c["att"] * P + lane).astype(jnp.uint32)
        base = seed + E2(g) * jnp.uint32(0x9E3779B9) + (E2(k) * 8 + j).astype(jnp.uint32) * jnp.uint32(0x85EBCA6B)
        r = [(_hash(base ^ jnp.uint32((0x27D4EB2F * (i + 1)) & 0xFFFFFFFF)) >> 2).astype(jnp.int32) for i in range(7)]
        sx = 4 + r[0] % (max_size - 3)
        sy = 4 + r[1] % (max_size - 3)
        last = E2(c["last"])
        ptx, pty, psx, psy, pew = f5(last, 0), f5(last, 5), f5(last, 10), f5(last, 15), f5(last, 20)
        exit_wall = (pew + 1 + r[4] % 3) % 4
        along_y = pty + 1 + r[5] % (psy - 2)
        along_x = ptx + 1 + r[5] % (psx - 2)
        dx = jnp.where(exit_wall == 0, ptx + psx - 1, jnp.where(exit_wall == 2, ptx, along_x))
        dy = jnp.where(exit_wall == 1, pty + psy - 1, jnp.where(exit_wall == 3, pty, along_y))
        entry = (exit_wall + 2) % 4
        off_y = dy - sy + 2 + r[6] % (sy - 2)
        off_x = dx - sx + 2 + r[6] % (sx - 2)
        tx = jnp.where(entry == 0, dx - sx + 1, jnp.where(entry == 2, dx, off_x))
        ty = jnp.where(entry == 1, dy - sy + 1, jnp.where(entry == 3, dy, off_y))
        # the first room's top-left corner is the random "entry door" position (one try only)
        fx, fy = r[2] % (width - 2), r[3] % (width - 2)
        f2 = E2(first)
        tx, ty = jnp.where(f2, fx, tx), jnp.where(f2, fy, ty)
        entry = jnp.where(f2, 2, entry)
        dx, dy = jnp.where(f2, fx, dx), jnp.where(f2, fy, dy)

        inside = (tx >= 0) & (ty >= 0) & (tx + sx <= width) & (ty + sy < height)
        T = lambda a: a[..., None]
        R = c["rooms"][:, None, :] if J > 1 else c["rooms"]
        rx, ry, rw, rh = f5(R, 0), f5(R, 5), f5(R, 10), f5(R, 15)
        apart = (T(tx + sx) < rx) | (rx + rw <= T(tx)) | (T(ty + sy) < ry) | (ry + rh <= T(ty))
        others = (slots[:, None, :] if J > 1 else slots) < T(E2(k) - 1)  # MiniGrid skips the previous room (they share a wall)
        allowed = ~f2 | (j == 0)  # the first room has one try (j < 8 always holds)
        ok_j = E2(live) & allowed & inside & jnp.all(apart | ~others, -1)  # [P, J]
        if J == 1:
            ok, take = ok_j, lambda a: a
        else:
            ok, pick = jnp.any(ok_j, 1), jnp.argmax(ok_j, 1)
            take = lambda a: jnp.take_along_axis(a, pick[:, None], 1)[:, 0]
        slot = (slots == E1(k)) & E1(ok)
        tries = jnp.where(ok, 0, c["tries"] + J)
        dead = live & ~ok & (first | (tries >= 8))
        new_k = jnp.where(ok, k + 1, jnp.where(dead, 0, k))
        done = ok & (new_k == n)
        room = take(tx | (ty << 5) | (sx << 10) | (sy << 15) | (entry << 20))
        put = lambda v, old: jnp.where(slot, E1(v), old)
        return {
            "it": c["it"] + 1, "k": new_k, "tries": jnp.where(dead, 0, tries),
            "att": c["att"] + (dead | done), "succ": jnp.where(done, c["att"], c["succ"]),
            "rooms": put(room, c["rooms"]), "doors": put(take(dx | (dy << 5)), c["doors"]),
            "last": jnp.where(ok, room, c["last"]),
        }

    init = {
        "it": jnp.int32(0), "k": jnp.zeros(P, jnp.int32), "tries": jnp.zeros(P, jnp.int32),
        "att": jnp.zeros(P, jnp.int32), "succ": jnp.full(P, -1, jnp.int32),
        # slot 0 always holds a valid room (initially a 4x4 room at the corner)
        "rooms": jnp.full((P, n), (4 << 10) | (4 << 15), jnp.int32), "doors": jnp.zeros((P, n), jnp.int32),
        "last": jnp.zeros(P, jnp.int32),
    }
    c = jax.lax.while_loop(cond, body, init)
    found = jnp.any(c["succ"] >= 0)
    win = jnp.argmin(jnp.where(c["succ"] >= 0, c["succ"] * P + lane, big))
    # should the cap be reached: the lane with the longest chain so far (MiniGrid keeps the longest)
    fall = jnp.argmax(c["k"])
    pick = jnp.where(found, win, fall)
    R, D = c["rooms"][pick], c["doors"][pick]
    return {
        "top": jnp.stack([f5(R, 0), f5(R, 5)], -1), "size": jnp.stack([f5(R, 10), f5(R, 15)], -1),
        "entry": jnp.stack([f5(D, 0), f5(D, 5)], -1),
        "count": jnp.where(found, n, jnp.maximum(c["k"][fall], 1)), "iters": c["it"],
    }


class MultiRoom(E.MiniGridEnv):
    """``num_rooms`` rooms of side 4..``max_room_size`` chained by closed doors in a 25x25 grid.

    ``noisy_tv=True`` is RIDE's MultiRoomNoisyTV: a ball of random colour in the first room whose
    colour the ``drop`` action re-draws.
    """

    name = "multiroom"

    def __init__(self, num_rooms: int = 6, max_room_size: int = 10, size: int = 25, noisy_tv: bool = False,
                 max_steps: int | None = None, lanes: int | None = None, tries_per_iter: int | None = None):
        if num_rooms < 1 or max_room_size < 4:
            raise ValueError(f"MultiRoom needs num_rooms >= 1 and max_room_size >= 4, got {num_rooms}, {max_room_size}")
        super().__init__(size, size, 20 * num_rooms if max_steps is None else max_steps)
        self.num_rooms, self.max_room_size, self.noisy_tv = num_rooms, max_room_size, noisy_tv
        # parallel chain attempts per level: the big layouts need ~1e3-1e4 tries (as in MiniGrid)
        self.lanes = lanes if lanes is not None else (256 if num_rooms >= 10 and max_room_size >= 8 else 8)
        # speed only (the layouts do not depend on it): a GPU pays per loop iteration, a CPU per try
        self.tries_per_iter = tries_per_iter if tries_per_iter is not None else (1 if jax.default_backend() == "cpu" else 8)
        self.name = f"MultiRoom{'NoisyTV' if noisy_tv else ''}-N{num_rooms}-S{max_room_size}"

    def rooms(self, level: jax.Array) -> dict[str, jax.Array]:
        """The room chain of level ``level`` (tops, sizes, entry doors, count), for statistics."""
        return self._chain(jax.random.split(jax.random.PRNGKey(level))[0])

    def _chain(self, key: jax.Array) -> dict[str, jax.Array]:
        return room_chain(key, self.num_rooms, self.max_room_size, self.width, self.height, self.lanes,
                          self.tries_per_iter)

    def generate(self, key):
        k_chain, k_rest = jax.random.split(key)
        rng = G.Draws(k_rest, self.num_rooms + 6)
        ch = self._chain(k_chain)
        x, y = G.coords(self.width, self.height)
        top, size = ch["top"], ch["size"]
        valid = jnp.arange(self.num_rooms) < ch["count"]
        tx, ty = top[:, 0, None, None], top[:, 1, None, None]
        ex, ey = tx + size[:, 0, None, None] - 1, ty + size[:, 1, None, None] - 1
        box = (x >= tx) & (x <= ex) & (y >= ty) & (y <= ey)
        border = box & ((x == tx) | (x == ex) | (y == ty) | (y == ey)) & valid[:, None, None]
        grid = jnp.where(jnp.any(border, 0), E.WALL_CODE, E.EMPTY).astype(jnp.int32)
        # door colours: each differs from the previous door's
        steps = rng.int(0, 5, (self.num_rooms,))
        first = rng.int(0, E.NUM_COLORS)
        colors = (first + jnp.cumsum(jnp.where(jnp.arange(self.num_rooms) > 1, steps + 1, 0))) % E.NUM_COLORS
        for r in range(1, self.num_rooms):
            d = ch["entry"][r]
            grid = grid.at[d[0], d[1]].set(jnp.where(valid[r], E.door(colors[r], E.CLOSED), grid[d[0], d[1]]))
        room0 = G.in_rect(x, y, top[0], size[0])
        out = {}
        if self.noisy_tv:
            tv_color = rng.int(0, E.NUM_COLORS)
            grid, out["tv_pos"] = G.place_obj(rng.word(), grid, room0, E.pack(E.BALL, tv_color))
        pos, direction = G.place_agent(rng.word((2,)), grid, room0, front_check=False)
        last = jnp.maximum(ch["count"] - 1, 0)
        goal_area = G.in_rect(x, y, top[last], size[last]) & ~((x == pos[0]) & (y == pos[1]))
        grid, _ = G.place_obj(rng.word(), grid, goal_area, E.GOAL_CODE)
        out.update(grid=grid, pos=pos, dir=direction)
        return out
