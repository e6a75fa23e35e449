"""The Procgen-style pixel games: levels, rules, themes, protocol and compile-once behaviour."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_gen.envs import registry
from jaxrl_gen.envs.procgen import Heist, LongMaze, Maze, make_theme, solver
from jaxrl_gen.envs.procgen import themes as th
from jaxrl_gen.envs.wrappers import LevelSet

NUM = 24  # levels per game checked in bulk
GAMES = ["maze", "heist", "longmaze"]


class Compiled:
    """One game's jitted reset (vmapped over levels), step and render, shared by the tests."""

    def __init__(self, env, params):
        self.env, self.params = env, params
        self.reset = jax.jit(jax.vmap(env.reset_to_level, in_axes=(0, None)))
        self.traces = 0

        @jax.jit
        def step(key, state, action, params):
            self.traces += 1  # runs only while tracing
            return env.step(key, state, action, params)

        self.step = step
        self.render = jax.jit(env.render, static_argnames="size")
        self.obs, self.states = self.reset(jnp.arange(NUM, dtype=jnp.int32), params)

    def state(self, i: int):
        return jax.tree_util.tree_map(lambda x: x[i], self.states)

    def play(self, state, actions):
        """Step through ``actions``; returns the per-step (obs, state, reward, term, trunc)."""
        out = []
        for a in actions:
            obs, state, r, term, trunc, _ = self.step(jax.random.PRNGKey(0), state, jnp.int32(a), self.params)
            out.append((obs, state, float(r), bool(term), bool(trunc)))
        return out


_CACHE: dict[str, Compiled] = {}


def compiled(name: str) -> Compiled:
    if name not in _CACHE:
        env = {"maze": Maze, "heist": Heist, "longmaze": LongMaze}[name]("easy")
        _CACHE[name] = Compiled(env, env.default_params)
    return _CACHE[name]


def plan(name: str, state) -> list[int] | None:
    """A shortest solution of the level (via the NumPy BFS solver)."""
    if name == "heist":
        return solver.heist_plan(np.asarray(state.tiles), tuple(np.asarray(state.pos)), int(state.num_keys))
    path = solver.bfs_path(np.asarray(state.free), tuple(np.asarray(state.pos)), tuple(np.asarray(state.goal)))
    return None if path is None else solver.path_actions(path)


# --- every game -------------------------------------------------------------------------------


@pytest.mark.parametrize("name", GAMES)
def test_observations_are_uint8_64x64x3(name):
    g = compiled(name)
    assert g.obs.shape == (NUM, 64, 64, 3) and g.obs.dtype == jnp.uint8
    space = g.env.observation_space(g.params)
    assert space.shape == (64, 64, 3) and space.dtype == jnp.uint8
    assert g.env.action_space(g.params).n == 15
    if name == "maze":  # a larger resolution for videos (one extra compile, so one game only)
        big = g.render(g.state(0), g.state(0).theme, size=128)
        assert big.shape == (128, 128, 3) and big.dtype == jnp.uint8
        # the same scene: the agent's colour shows up about four times as often
        agent = np.asarray(g.env.renderer.atlas).reshape(th.NUM_PALETTES, th.NUM_TILES, -1, 4)
        colour = agent[int(g.state(0).theme.palette), th.AGENT_L, 8 * 16 + 9, :3]
        count = lambda img: np.all(np.asarray(img) == colour, axis=-1).sum()
        assert 2.5 < count(big) / max(count(g.obs[0]), 1) < 6


@pytest.mark.parametrize("name", GAMES)
def test_level_is_a_pure_function_of_its_seed(name):
    g = compiled(name)
    obs2, states2 = g.reset(jnp.arange(NUM, dtype=jnp.int32), g.params)
    chex.assert_trees_all_equal((g.obs, g.states), (obs2, states2))
    # different seeds give different levels (all distinct observations)
    flat = np.asarray(g.obs).reshape(NUM, -1)
    assert len({row.tobytes() for row in flat}) == NUM
    assert np.array_equal(np.asarray(g.states.level), np.arange(NUM))


@pytest.mark.parametrize("name", GAMES)
def test_every_level_is_solvable_and_solving_it_pays_10(name):
    g = compiled(name)
    for i in range(NUM):
        actions = plan(name, g.state(i))
        assert actions, f"{name} level {i} has no solution"
    # play three levels to the end: no reward on the way, 10 and termination on arrival
    for i in range(3):
        trace = g.play(g.state(i), plan(name, g.state(i)))
        rewards = [t[2] for t in trace]
        assert rewards[:-1] == [0.0] * (len(trace) - 1) and rewards[-1] == 10.0
        assert [t[3] for t in trace] == [False] * (len(trace) - 1) + [True]
        assert not any(t[4] for t in trace)


@pytest.mark.parametrize("name", GAMES)
def test_rerender_under_another_theme(name):
    g = compiled(name)
    state = g.state(1)
    other = make_theme((int(state.theme.background) % (th.NUM_BACKGROUNDS - 1)) + 1,
                       (int(state.theme.palette) + 3) % th.NUM_PALETTES, 17)
    before = jax.tree_util.tree_map(np.asarray, state)
    img_own = g.render(state, state.theme)
    img_other = g.render(state, other)
    assert np.array_equal(img_own, g.obs[1])
    assert (np.asarray(img_own) != np.asarray(img_other)).mean() > 0.2
    chex.assert_trees_all_equal(before, jax.tree_util.tree_map(np.asarray, state))
    # a whole solved episode from the re-themed state: same states and rewards (the +10 included),
    # every observation drawn in the new theme
    actions = plan(name, state)
    own, themed = g.play(state, actions), g.play(state.replace(theme=other), actions)
    assert [t[2] for t in own] == [t[2] for t in themed] and own[-1][2] == 10.0
    assert [t[3] for t in own] == [t[3] for t in themed]
    for (o1, s1, *_), (o2, s2, *_) in zip(own, themed):
        chex.assert_trees_all_equal(s1.replace(theme=other), s2)
        assert np.array_equal(o2, g.render(s1, other)) and not np.array_equal(o1, o2)


@pytest.mark.parametrize("name", GAMES)
def test_background_change_only_touches_transparent_pixels(name):
    g = compiled(name)
    state = g.state(2)
    pal = int(state.theme.palette)
    a = np.asarray(g.render(state, make_theme(0, pal)))
    b = np.asarray(g.render(state, make_theme(5, pal)))
    black = np.all(a == 0, axis=-1)
    changed = np.any(a != b, axis=-1)
    assert changed.any()
    assert not (changed & ~black).any()  # walls and sprites keep their pixels


@pytest.mark.parametrize("name", GAMES)
def test_themes_are_drawn_independently_of_the_layout(name):
    g = compiled(name)
    themes = {(int(b), int(p)) for b, p in zip(g.states.theme.background, g.states.theme.palette)}
    assert len(themes) > NUM // 2
    no_bg = g.params.replace(use_backgrounds=False, restrict_themes=True)
    _, plain = g.reset(jnp.arange(NUM, dtype=jnp.int32), no_bg)
    assert np.all(np.asarray(plain.theme.background) == 0) and np.all(np.asarray(plain.theme.palette) == 0)
    # the layout does not depend on the theme options
    layout = lambda s: s.tiles if name == "heist" else s.free
    assert np.array_equal(layout(plain), layout(g.states))


@pytest.mark.parametrize("name", GAMES)
def test_action_rule_diagonals_move_horizontally(name):
    g = compiled(name)
    state = g.state(0)
    big = state.free if name != "heist" else state.tiles
    # an open room around the agent (kept inside the border)
    if name == "heist":
        room = jnp.full_like(big, th.WALL).at[1:-1, 1:-1].set(th.FLOOR)
        state = state.replace(tiles=room)
    else:
        state = state.replace(free=jnp.zeros_like(big).at[1:-1, 1:-1].set(True))
    centre = jnp.array([big.shape[0] // 2, big.shape[1] // 2], jnp.int32)
    state = state.replace(pos=centre)
    if name != "heist":
        state = state.replace(goal=jnp.array([1, 1], jnp.int32))
    expected = {0: (0, -1), 1: (0, -1), 2: (0, -1), 3: (1, 0), 4: (0, 0), 5: (-1, 0),
                6: (0, 1), 7: (0, 1), 8: (0, 1)}
    expected.update({a: (0, 0) for a in range(9, 15)})
    for a, d in expected.items():
        _, s, _, _, _, _ = g.step(jax.random.PRNGKey(0), state, jnp.int32(a), g.params)
        assert tuple(np.asarray(s.pos - centre)) == d, (a, d)
    # sprite faces the last horizontal move
    _, s, _, _, _, _ = g.step(jax.random.PRNGKey(0), state, jnp.int32(7), g.params)
    assert int(s.facing) == 1
    _, s, _, _, _, _ = g.step(jax.random.PRNGKey(0), s, jnp.int32(5), g.params)
    assert int(s.facing) == 1


@pytest.mark.parametrize("name", GAMES)
def test_walls_block_and_timeout_truncates(name):
    g = compiled(name)
    state = g.state(3)
    params = g.params.replace(max_steps=3)
    passable = np.asarray(state.free if name != "heist" else (state.tiles != th.WALL))
    pos = tuple(np.asarray(state.pos))
    walls = [a for (dr, dc), a in solver.MOVE_ACTIONS.items()
             if not (0 <= pos[0] + dr < passable.shape[0] and 0 <= pos[1] + dc < passable.shape[1])
             or not passable[pos[0] + dr, pos[1] + dc]]
    assert walls
    for t in range(3):
        _, state, r, term, trunc, _ = g.step(jax.random.PRNGKey(t), state, jnp.int32(walls[0]), params)
        assert tuple(np.asarray(state.pos)) == pos and float(r) == 0.0 and not bool(term)
        assert bool(trunc) == (t == 2)


@chex.assert_max_traces(n=1)
def _maze_reset(level, params):
    return compiled("maze").env.reset_to_level(level, params)


@chex.assert_max_traces(n=1)
def _maze_step(key, state, action, params):
    return compiled("maze").env.step(key, state, action, params)


def test_reset_and_step_compile_once():
    reset, step = jax.jit(_maze_reset), jax.jit(_maze_step)
    g = compiled("maze")
    for lvl in [0, 7, 123456]:
        _, state = reset(jnp.int32(lvl), g.params.replace(max_steps=lvl + 1))
        for a in range(3):
            _, state, _, _, _, _ = step(jax.random.PRNGKey(a), state, jnp.int32(a), g.params)
    # every game's shared step was traced once although the tests fed it many states and params
    for name in GAMES:
        h = compiled(name)
        h.step(jax.random.PRNGKey(0), h.state(1), jnp.int32(1), h.params.replace(max_steps=7))
        assert h.traces == 1, name


@pytest.mark.parametrize("name", GAMES)
def test_train_and_test_level_sets(name):
    """The presets follow Procgen's protocol: train on [0, 200), test on the full distribution."""
    preset = registry.get_preset(name)
    env, params = registry.make(name)
    train = preset.train_levels()
    test = preset.test_levels(train)
    assert (train.num_levels, train.start_level) == (200, 0) and test.num_levels == 0
    assert params.max_steps == (1000 if name == "heist" else 500)
    g = compiled(name)
    levels = LevelSet(num_levels=5, start_level=10).sample(jax.random.PRNGKey(0), (NUM,))
    obs, states = g.reset(levels, g.params)
    assert set(np.asarray(states.level).tolist()) == set(range(10, 15))
    # a level drawn from the set is exactly the level of that seed
    i = int(np.argmax(np.asarray(levels) == 12))
    assert np.array_equal(obs[i], g.obs[12])
    full = LevelSet(0, 0).sample(jax.random.PRNGKey(1), (1000,))
    assert np.asarray(full).max() > 10**8


# --- game-specific rules ----------------------------------------------------------------------


def _bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    rows, cols = np.where(mask.any(1))[0], np.where(mask.any(0))[0]
    return rows[0], rows[-1], cols[0], cols[-1]


_LAYOUTS: dict[str, tuple[np.ndarray, ...]] = {}


def maze_layouts(mode: str) -> tuple[np.ndarray, ...]:
    """(free, start, goal) of Maze levels 0..399."""
    if mode not in _LAYOUTS:
        env = Maze(mode)
        gen = jax.jit(jax.vmap(lambda l: env.generate(jax.random.PRNGKey(l))))
        _LAYOUTS[mode] = jax.tree_util.tree_map(np.asarray, gen(jnp.arange(400)))
    return _LAYOUTS[mode]


@pytest.mark.parametrize("mode,world", [("easy", 15), ("hard", 25), ("memory", 31)])
def test_maze_sizes_centring_start_and_cheese(mode, world):
    free, start, goal = maze_layouts(mode)
    sizes = set()
    for f, s, gl in zip(free, start, goal):
        r0, r1, c0, c1 = _bbox(f)
        n = r1 - r0 + 1
        assert n == c1 - c0 + 1 and n % 2 == 1 and 3 <= n <= world
        assert r0 == c0 == (world - n) // 2  # centred
        k = (n + 1) // 2
        assert f.sum() == 2 * k * k - 1  # a perfect maze: k^2 cells and k^2 - 1 carved walls
        assert reach_all(f, s)
        assert tuple(s) == (r1, c0)  # bottom-left corner
        assert f[tuple(gl)] and tuple(gl) != tuple(s)
        sizes.add(n)
    assert sizes == set(range(3, world + 1, 2))


def reach_all(free: np.ndarray, start) -> bool:
    return bool(np.array_equal(solver.reachable(free, tuple(start)), free))


def test_maze_cheese_is_uniform_over_free_cells():
    _, start, goal = maze_layouts("easy")
    # a k x k-node maze has k^2 - 1 free node cells besides the start and k^2 - 1 corridor cells;
    # the start is a node, so a cheese whose parity differs from it is on a corridor
    on_corridor = [bool((g % 2 != s % 2).any()) for g, s in zip(goal, start)]
    assert 0.4 < np.mean(on_corridor) < 0.6


def test_heist_locks_keys_and_order():
    g = compiled("heist")
    counts = np.asarray(g.states.num_keys)
    assert counts.min() == 0 and counts.max() >= 2
    for i in range(NUM):
        tiles = np.asarray(g.states.tiles[i])
        n = int(counts[i])
        for k in range(3):
            assert (tiles == th.KEY0 + k).sum() == (k < n)
            assert (tiles == th.LOCK0 + k).sum() == (k < n)
        assert (tiles == th.GOAL).sum() == 1
        start = tuple(np.asarray(g.states.pos[i]))
        # with locks < k open, key k is unreachable; with locks < k and key k-1's lock ... in order
        for k in range(n + 1):
            target = th.GOAL if k == n else th.KEY0 + k
            open_locks = [th.LOCK0 + j for j in range(k)]
            closed = np.isin(tiles, [th.LOCK0 + j for j in range(3)]) & ~np.isin(tiles, open_locks)
            seen = solver.reachable((tiles != th.WALL) & ~closed, start)
            assert seen[tiles == target].all()
            if k > 0:
                fewer = closed | (tiles == th.LOCK0 + k - 1)
                assert not solver.reachable((tiles != th.WALL) & ~fewer, start)[tiles == target].any()


def test_heist_keys_open_locks_and_show_in_the_hud():
    g = compiled("heist")
    i = int(np.argmax(np.asarray(g.states.num_keys) >= 1))
    state = g.state(i)
    trace = g.play(state, plan("heist", state))
    has = np.array([np.asarray(t[1].has_keys) for t in trace])
    first = int(np.argmax(has[:, 0]))
    assert not has[:first].any() and has[first:, 0].all()
    # the key left the board and appeared in the top-right corner
    assert not (np.asarray(trace[first][1].tiles) == th.KEY0).any()
    before = np.asarray(trace[first - 1][0]) if first else np.asarray(g.obs[i])
    after = np.asarray(trace[first][0])
    assert (before[:8, 48:] != after[:8, 48:]).any()
    final = np.asarray(trace[-1][1].tiles)
    assert not np.isin(final, [th.LOCK0 + k for k in range(int(state.num_keys))]).any()


def test_heist_locked_door_blocks_without_key():
    g = compiled("heist")
    i = int(np.argmax(np.asarray(g.states.num_keys) >= 1))
    state = g.state(i)
    lock = np.argwhere(np.asarray(state.tiles) == th.LOCK0)[0]
    # stand next to the lock (on some free neighbour) and walk into it
    for (dr, dc), a in solver.MOVE_ACTIONS.items():
        nb = lock - np.array([dr, dc])
        if np.asarray(state.tiles)[tuple(nb)] == th.FLOOR:
            s = state.replace(pos=jnp.asarray(nb, jnp.int32))
            _, s1, _, _, _, _ = g.step(jax.random.PRNGKey(0), s, jnp.int32(a), g.params)
            assert tuple(np.asarray(s1.pos)) == tuple(nb)
            s = s.replace(has_keys=jnp.array([True, False, False]))
            _, s2, _, _, _, _ = g.step(jax.random.PRNGKey(0), s, jnp.int32(a), g.params)
            assert tuple(np.asarray(s2.pos)) == tuple(lock)
            assert int(s2.tiles[lock[0], lock[1]]) == th.FLOOR
            return
    raise AssertionError("lock without a free neighbour")


def test_longmaze_length_varies_and_goal_is_out_of_sight():
    g = compiled("longmaze")
    lengths = np.asarray(g.states.length)
    assert len(set(lengths.tolist())) > 8
    free = np.asarray(g.states.free)
    for i in range(NUM):
        n = lengths[i]
        assert free[i][:, 2 * n:].sum() == 0 and free[i][:, 2 * n - 1].any()  # level ends at its length
        assert int(g.states.pos[i][1]) == 1 and int(g.states.goal[i][1]) == 2 * n - 1
    # a far goal is invisible: moving it does not change the first frame
    i = int(np.argmax(lengths > 10))
    state = g.state(i)
    moved = state.replace(goal=state.goal.at[1].add(-2))
    assert np.array_equal(g.render(state, state.theme), g.render(moved, state.theme))
    near = state.replace(goal=state.pos.at[1].add(2))
    assert not np.array_equal(g.render(state, state.theme), g.render(near, state.theme))


def test_longmaze_view_scrolls_with_the_agent():
    g = compiled("longmaze")
    state = g.state(4)
    trace = g.play(state, plan("longmaze", state)[:6])
    frames = [np.asarray(g.obs[4])] + [np.asarray(t[0]) for t in trace]
    assert all(not np.array_equal(a, b) for a, b in zip(frames[:-1], frames[1:]))


@pytest.mark.parametrize("cls", [Heist, LongMaze])
def test_hard_mode_levels_are_solvable(cls):
    env = cls("hard")
    if cls is Heist:
        gen = jax.jit(jax.vmap(lambda l: env.generate(jax.random.PRNGKey(l))))
        tiles, start, keys = map(np.asarray, gen(jnp.arange(40)))
        assert tiles.shape[1:] == (13, 13) and keys.max() == 3
        for t, s, k in zip(tiles, start, keys):
            assert solver.heist_plan(t, tuple(s), int(k)) is not None
    else:
        gen = jax.jit(jax.vmap(lambda l: env.generate(jax.random.PRNGKey(l), 0.25)))
        free, start, goal, length = map(np.asarray, gen(jnp.arange(40)))
        assert free.shape[1:] == (9, 81) and length.max() > 30
        for f, s, g in zip(free, start, goal):
            assert solver.bfs_path(f, tuple(s), tuple(g)) is not None


def test_render_batches_over_states_and_themes():
    g = compiled("maze")
    themes = jax.vmap(lambda b, p: make_theme(0, 0).replace(background=b, palette=p))(
        jnp.arange(NUM, dtype=jnp.int32) % th.NUM_BACKGROUNDS, jnp.arange(NUM, dtype=jnp.int32) % th.NUM_PALETTES)
    batch = jax.jit(jax.vmap(g.env.render))(g.states, themes)
    assert batch.shape == (NUM, 64, 64, 3)
    for i in [0, 5, 13]:
        assert np.array_equal(batch[i], g.render(g.state(i), jax.tree_util.tree_map(lambda x: x[i], themes)))


def test_other_backgrounds_change_only_the_background():
    g = compiled("maze")
    state = g.state(6)
    variants = th.other_backgrounds(state.theme, jax.random.PRNGKey(0), 200)
    bgs = np.asarray(variants.background)
    own = int(state.theme.background)
    assert set(bgs.tolist()) == set(range(1, th.NUM_BACKGROUNDS)) - {own}
    assert np.all(np.asarray(variants.palette) == int(state.theme.palette))
    imgs = jax.jit(jax.vmap(g.env.render, in_axes=(None, 0)))(state, jax.tree_util.tree_map(lambda x: x[:3], variants))
    assert imgs.shape == (3, 64, 64, 3) and not np.array_equal(imgs[0], g.obs[6])
    # pixels over wall cells (the world is 15 cells across 64 px) are the same in every variant
    cell = ((np.arange(64) + 0.5) * 15 / 64).astype(int)
    wall_px = np.asarray(g.env.tiles(state))[cell[:, None], cell[None, :]] == th.WALL
    assert wall_px.any() and all(np.array_equal(np.asarray(i)[wall_px], np.asarray(g.obs[6])[wall_px]) for i in imgs)


def test_maze_memory_mode_is_agent_centred():
    env, params = registry.make("maze-memory")
    reset = jax.jit(env.reset_to_level)
    step = jax.jit(env.step)
    obs, state = reset(jnp.int32(3), params)
    assert obs.shape == (64, 64, 3) and state.free.shape == (31, 31)
    path = solver.bfs_path(np.asarray(state.free), tuple(np.asarray(state.pos)), tuple(np.asarray(state.goal)))
    assert path is not None
    obs1, state1, *_ = step(jax.random.PRNGKey(0), state, jnp.int32(solver.path_actions(path)[0]), params)
    # the agent stays in the centre cell of the view while the maze moves under it
    atlas = np.asarray(env.renderer.atlas).reshape(th.NUM_PALETTES, th.NUM_TILES, -1, 4)
    colour = atlas[int(state.theme.palette), th.AGENT_L, 8 * 16 + 9, :3]
    for img in (obs, obs1):
        hits = np.argwhere(np.all(np.asarray(img) == colour, axis=-1))
        assert len(hits) and hits.min() >= 28 and hits.max() < 36
    assert not np.array_equal(obs, obs1)
