"""MiniGrid's world in pure JAX: cells, the 7 actions, the egocentric view and encodings.

A grid is an int32 array indexed ``[x, y]`` (as MiniGrid's ``Grid.encode``), one packed code per
cell::

    code = type | colour << 4 | state << 7 | inner_type << 9 | inner_colour << 13

with MiniGrid's tables (``OBJECT_TO_IDX``, ``COLOR_TO_IDX``, ``STATE_TO_IDX``); ``state`` is only
used by doors (0 open, 1 closed, 2 locked) and ``inner_*`` is the object inside a box (0 = empty
box). An empty cell is ``EMPTY`` (= 1, MiniGrid's ``None``); the carried object is a code too, 0
when the agent carries nothing. The low 9 bits are exactly what MiniGrid encodes for a cell.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from jaxrl_gen.envs.core import EnvParams, EnvState, Environment
from jaxrl_gen.envs.spaces import Box, Discrete

# --- MiniGrid's tables (minigrid/core/constants.py) ----------------------------------------
UNSEEN, EMPTY, WALL, FLOOR, DOOR, KEY, BALL, BOX, GOAL, LAVA, AGENT = range(11)
OBJECT_TO_IDX = {
    "unseen": UNSEEN, "empty": EMPTY, "wall": WALL, "floor": FLOOR, "door": DOOR, "key": KEY,
    "ball": BALL, "box": BOX, "goal": GOAL, "lava": LAVA, "agent": AGENT,
}
RED, GREEN, BLUE, PURPLE, YELLOW, GREY = range(6)
COLOR_TO_IDX = {"red": RED, "green": GREEN, "blue": BLUE, "purple": PURPLE, "yellow": YELLOW, "grey": GREY}
#: MiniGrid's ``COLOR_NAMES`` (sorted names) as colour indices: blue, green, grey, purple, red, yellow
COLOR_NAMES_IDX = (BLUE, GREEN, GREY, PURPLE, RED, YELLOW)
OPEN, CLOSED, LOCKED = 0, 1, 2
NUM_COLORS = 6

# actions (minigrid/core/actions.py)
LEFT, RIGHT, FORWARD, PICKUP, DROP, TOGGLE, DONE = range(7)
NUM_ACTIONS = 7

#: DIR_TO_VEC: 0 right (+x), 1 down (+y), 2 left, 3 up
DIR_TO_VEC = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], np.int32)

VIEW = 7  # agent_view_size


def pack(obj_type: Any, color: Any = 0, state: Any = 0, inner_type: Any = 0, inner_color: Any = 0) -> Any:
    """Pack a cell (works on Python ints and on JAX/NumPy arrays)."""
    return obj_type | (color << 4) | (state << 7) | (inner_type << 9) | (inner_color << 13)


def cell_type(code: jax.Array) -> jax.Array:
    return code & 15


def cell_color(code: jax.Array) -> jax.Array:
    return (code >> 4) & 7


def cell_state(code: jax.Array) -> jax.Array:
    return (code >> 7) & 3


def box_inner(code: jax.Array) -> jax.Array:
    """The packed code of the object inside a box (0 if none)."""
    return (code >> 9) & 15 | (((code >> 13) & 7) << 4)


WALL_CODE = pack(WALL, GREY)
GOAL_CODE = pack(GOAL, GREEN)


def door(color: Any, state: Any = CLOSED) -> Any:
    return pack(DOOR, color, state)


def encode_cells(code: jax.Array) -> jax.Array:
    """``(type, colour, state)`` uint8 channels of packed codes (MiniGrid's ``WorldObj.encode``)."""
    return jnp.stack([cell_type(code), cell_color(code), cell_state(code)], -1).astype(jnp.uint8)


def _view_offsets() -> np.ndarray:
    """World offsets ``[dir, vx, vy, 2]`` of every view cell; the agent sits at view ``(3, 6)``.

    MiniGrid slices the grid and rotates it left ``dir + 1`` times; equivalently view cell
    ``(i, j)`` is world ``agent + f * (6 - j) + r * (i - 3)`` with ``f`` the facing vector and
    ``r = (-f_y, f_x)`` the vector to the agent's right.
    """
    out = np.zeros((4, VIEW, VIEW, 2), np.int32)
    for d in range(4):
        f = DIR_TO_VEC[d]
        r = np.array([-f[1], f[0]])
        for i in range(VIEW):
            for j in range(VIEW):
                out[d, i, j] = f * (VIEW - 1 - j) + r * (i - VIEW // 2)
    return out


VIEW_OFFSETS = _view_offsets()


def see_behind(code: jax.Array) -> jax.Array:
    """Walls and doors that are not open block sight; everything else is see-through."""
    t = cell_type(code)
    return ~((t == WALL) | ((t == DOOR) & (cell_state(code) != OPEN)))


def _rev7(x: np.ndarray) -> np.ndarray:
    """Reverse the low 7 bits."""
    return ((x & 1) << 6) | ((x & 2) << 4) | ((x & 4) << 2) | (x & 8) | ((x & 16) >> 2) | ((x & 32) >> 4) | ((x & 64) >> 6)


def _row_table() -> np.ndarray:
    """MiniGrid's per-row visibility step for every (visible row, see-through row) pair.

    A row is a 7-bit integer (bit i = column i). The left-to-right sweep spreads visibility from
    visible see-through cells to the next cell: through a run of see-through cells that is the
    carry chain of ``t + s`` (``s`` the visible see-through cells, columns 0..5); the right-to-left
    sweep is the same on bit-reversed rows. Each spreading cell also marks itself and the cell it
    spreads to in the row above. Entry ``m | t << 7`` holds ``visible_row | row_above << 7``.
    """
    n, full, src = VIEW, 127, 63
    key = np.arange(1 << (2 * n), dtype=np.int64)
    m, t = key & full, key >> n
    m = (m | ((t + (m & t & src)) ^ t)) & full
    a = m & t & src
    up = a | (a << 1)
    tr, mr = _rev7(t), _rev7(m)
    mr = (mr | ((tr + (mr & tr & src)) ^ tr)) & full
    m = _rev7(mr)
    b = m & t & (full ^ 1)
    up = (up | b | (b >> 1)) & full
    return (m | (up << n)).astype(np.int32)


_VIS_TABLE = _row_table()


def process_vis(transparent: jax.Array) -> jax.Array:
    """MiniGrid's ``Grid.process_vis`` on a ``[7, 7]`` view (indexed ``[i, j]``, agent at (3, 6)).

    Rows are processed bottom-up; in each row a left-to-right then a right-to-left sweep spreads
    visibility from visible see-through cells to their neighbour and to the two cells above. One
    row is one lookup in a 16K-entry table (:func:`_row_table`), 16x faster than the bit
    arithmetic itself under XLA on the CPU.
    """
    n = VIEW
    tt = transparent.astype(jnp.int32)
    trows = tt[0]
    for i in range(1, n):
        trows = trows | (tt[i] << i)
    table = jnp.asarray(_VIS_TABLE)
    row = jnp.int32(1 << (n // 2))
    out = []
    for j in range(n - 1, -1, -1):
        v = table[row | (trows[j] << n)]
        out.append(v & 127)
        row = v >> n
    bits = jnp.stack(out[::-1])  # [j], bit i
    return ((bits[None, :] >> jnp.arange(n)[:, None]) & 1).astype(jnp.bool_)


def view_cells(grid: jax.Array, pos: jax.Array, direction: jax.Array) -> jax.Array:
    """The ``[7, 7]`` packed codes in front of the agent (out-of-grid cells are walls)."""
    off = jnp.asarray(VIEW_OFFSETS)[direction]
    x = pos[0] + off[..., 0]
    y = pos[1] + off[..., 1]
    w, h = grid.shape
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    cells = grid[jnp.clip(x, 0, w - 1), jnp.clip(y, 0, h - 1)]
    return jnp.where(inside, cells, WALL_CODE)


_AGENT_CELL = np.zeros((VIEW, VIEW), bool)
_AGENT_CELL[VIEW // 2, VIEW - 1] = True


def egocentric_obs(grid: jax.Array, pos: jax.Array, direction: jax.Array, carrying: jax.Array) -> jax.Array:
    """MiniGrid's ``gen_obs()['image']``: uint8 ``[7, 7, 3]`` indexed ``[x, y]``, unseen cells 0."""
    cells = view_cells(grid, pos, direction)
    vis = process_vis(see_behind(cells))
    agent_cell = jnp.where(carrying > 0, carrying, EMPTY)
    cells = jnp.where(jnp.asarray(_AGENT_CELL), agent_cell, cells)
    packed = cell_type(cells) | (cell_color(cells) << 8) | (cell_state(cells) << 16)
    return jax.lax.bitcast_convert_type(jnp.where(vis, packed, 0), jnp.uint8)[..., :3]


def full_obs(grid: jax.Array, pos: jax.Array, direction: jax.Array) -> jax.Array:
    """MiniGrid's ``FullyObsWrapper`` image: ``[W, H, 3]`` with the agent cell ``(10, 0, dir)``."""
    enc = encode_cells(grid)
    agent = jnp.stack([jnp.uint8(AGENT), jnp.uint8(RED), direction.astype(jnp.uint8)])
    return enc.at[pos[0], pos[1]].set(agent)


@struct.dataclass
class MiniGridParams(EnvParams):
    max_steps: int = 100


@struct.dataclass
class MiniGridState(EnvState):
    grid: jax.Array  # [W, H] int32 packed cells
    pos: jax.Array  # [2] int32 (x, y)
    dir: jax.Array  # int32 in 0..3
    carrying: jax.Array  # int32 packed code, 0 = nothing
    target: jax.Array  # packed code whose pickup ends the episode with success (0 = none)
    tv_pos: jax.Array  # [2] int32: NoisyTV ball position (unused elsewhere)


def transition(
    grid: jax.Array, pos: jax.Array, direction: jax.Array, carrying: jax.Array, action: jax.Array,
    noisy_tv: bool = False, tv_pos: jax.Array | None = None, tv_color: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
    """MiniGrid's ``step`` rules for one action.

    Returns ``(grid, pos, dir, carrying, reached_goal, reached_lava)``. With ``noisy_tv`` the
    drop action recolours the ball at ``tv_pos`` (or the carried ball) to ``tv_color`` instead
    of dropping, as in RIDE's ``MultiRoomNoisyTVEnv``.
    """
    vec = jnp.asarray(DIR_TO_VEC)[direction]
    fwd = pos + vec
    fcell = grid[fwd[0], fwd[1]]
    ftype, fcolor, fstate = cell_type(fcell), cell_color(fcell), cell_state(fcell)
    is_door = ftype == DOOR
    overlap = (ftype == EMPTY) | (ftype == GOAL) | (ftype == FLOOR) | (ftype == LAVA) | (is_door & (fstate == OPEN))
    can_pick = (ftype == KEY) | (ftype == BALL) | (ftype == BOX)
    empty_hand = carrying == 0

    a_fwd, a_pick, a_drop, a_tog = action == FORWARD, action == PICKUP, action == DROP, action == TOGGLE

    new_dir = jnp.where(action == LEFT, (direction + 3) % 4, jnp.where(action == RIGHT, (direction + 1) % 4, direction))
    new_pos = jnp.where(a_fwd & overlap, fwd, pos)
    goal = a_fwd & (ftype == GOAL)
    lava = a_fwd & (ftype == LAVA)

    pick = a_pick & can_pick & empty_hand
    if noisy_tv:
        drop = jnp.zeros((), jnp.bool_)
    else:
        drop = a_drop & (ftype == EMPTY) & ~empty_hand
    # toggling: a locked door opens with a key of its colour; other doors flip; a box opens
    has_key = (cell_type(carrying) == KEY) & (cell_color(carrying) == fcolor) & ~empty_hand
    door_state = jnp.where(fstate == LOCKED, jnp.where(has_key, OPEN, LOCKED), jnp.where(fstate == OPEN, CLOSED, OPEN))
    toggled_door = pack(DOOR, fcolor, door_state)
    inner = box_inner(fcell)
    opened_box = jnp.where(inner > 0, inner, EMPTY)
    toggled = jnp.where(is_door, toggled_door, jnp.where(ftype == BOX, opened_box, fcell))

    new_cell = jnp.where(pick, EMPTY, jnp.where(drop, carrying, jnp.where(a_tog, toggled, fcell)))
    new_carry = jnp.where(pick, fcell, jnp.where(drop, 0, carrying))
    grid = grid.at[fwd[0], fwd[1]].set(new_cell)
    if noisy_tv:
        recolor = lambda c: (c & ~(7 << 4)) | (tv_color << 4)
        tv = action == DROP
        carried_ball = cell_type(new_carry) == BALL
        new_carry = jnp.where(tv & carried_ball, recolor(new_carry), new_carry)
        tv_cell = grid[tv_pos[0], tv_pos[1]]
        on_grid = tv & ~carried_ball & (cell_type(tv_cell) == BALL)
        grid = grid.at[tv_pos[0], tv_pos[1]].set(jnp.where(on_grid, recolor(tv_cell), tv_cell))
    return grid, new_pos, new_dir, new_carry, goal, lava


class MiniGridEnv(Environment):
    """Base class of the MiniGrid task families: subclasses implement :meth:`generate`.

    Observation: the 7x7x3 uint8 egocentric ``image``. The direction, the fully observed
    encoding and RGB renders are methods taking the state.
    """

    name = "minigrid"
    noisy_tv: bool = False

    def __init__(self, width: int, height: int, max_steps: int):
        self.width, self.height = width, height
        self._max_steps = max_steps

    @property
    def default_params(self) -> MiniGridParams:
        return MiniGridParams(max_steps=self._max_steps)

    def generate(self, key: jax.Array) -> dict[str, jax.Array]:
        """Build a level: a dict with ``grid``, ``pos``, ``dir`` and optionally ``target``, ``tv_pos``."""
        raise NotImplementedError

    # --- the protocol ---------------------------------------------------------------------
    def reset_level(self, level: jax.Array, params: MiniGridParams) -> tuple[jax.Array, MiniGridState]:
        # the barrier keeps XLA from fusing (and so recomputing) the generator into the view gather
        lv = jax.lax.optimization_barrier(self.generate(jax.random.PRNGKey(level)))
        state = MiniGridState(
            time=jnp.zeros((), jnp.int32), level=level, grid=lv["grid"].astype(jnp.int32),
            pos=lv["pos"].astype(jnp.int32), dir=jnp.asarray(lv["dir"], jnp.int32),
            carrying=jnp.zeros((), jnp.int32), target=jnp.asarray(lv.get("target", 0), jnp.int32),
            tv_pos=jnp.asarray(lv.get("tv_pos", jnp.zeros(2, jnp.int32)), jnp.int32),
        )
        return self.observe(state), state

    def step_env(self, key, state: MiniGridState, action, params: MiniGridParams):
        action = jnp.asarray(action, jnp.int32)
        tv_color = jax.random.randint(key, (), 0, NUM_COLORS) if self.noisy_tv else None
        grid, pos, direction, carrying, goal, lava = transition(
            state.grid, state.pos, state.dir, state.carrying, action, self.noisy_tv, state.tv_pos, tv_color
        )
        picked = (action == PICKUP) & (state.target > 0) & (carrying == state.target)
        success = goal | picked
        reward = jnp.where(success, 1.0 - 0.9 * state.time / params.max_steps, 0.0)
        state = state.replace(grid=grid, pos=pos, dir=direction, carrying=carrying)
        terminated = success | lava
        return self.observe(state), state, reward, terminated, {"success": success}

    def observation_space(self, params):
        return Box(0, 255, (VIEW, VIEW, 3), jnp.uint8)

    def action_space(self, params):
        return Discrete(NUM_ACTIONS)

    # --- views of the state -----------------------------------------------------------------
    def observe(self, state: MiniGridState) -> jax.Array:
        """The egocentric ``image`` (the observation)."""
        return egocentric_obs(state.grid, state.pos, state.dir, state.carrying)

    def direction(self, state: MiniGridState) -> jax.Array:
        """MiniGrid's ``obs['direction']``."""
        return state.dir

    def full_obs(self, state: MiniGridState) -> jax.Array:
        """The fully observed ``[W, H, 3]`` encoding RIDE's episodic counts key on."""
        return full_obs(state.grid, state.pos, state.dir)

    def render(self, state: MiniGridState, tile_size: int = 32, highlight: bool = True) -> jax.Array:
        """RGB ``[H * tile, W * tile, 3]`` image of the whole grid (as MiniGrid's ``rgb_array``)."""
        from jaxrl_gen.envs.minigrid.render import render_full

        return render_full(state, tile_size, highlight)

    def render_view(self, state: MiniGridState, tile_size: int = 32) -> jax.Array:
        """RGB ``[7 * tile, 7 * tile, 3]`` image of the agent's view (MiniGrid's ``agent_pov``)."""
        from jaxrl_gen.envs.minigrid.render import render_pov

        return render_pov(state, tile_size)
