"""The maze generator is Kruskal's algorithm: same walls as a sequential Kruskal on the same order."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.procgen import mazegen


def kruskal_reference(order: np.ndarray, kr: int, kc: int, rows: int, cols: int) -> np.ndarray:
    """Procgen's loop: visit walls in ``order``, carve those joining two unconnected cells."""
    u, v, _ = mazegen._edges(rows, cols)
    parent = list(range(rows * cols))

    def find(x: int) -> int:
        while parent[x] != x:
            x = parent[x]
        return x

    carved = np.zeros(len(u), bool)
    for e in order:
        a, b = int(u[e]), int(v[e])
        if not (a // cols < kr and a % cols < kc and b // cols < kr and b % cols < kc):
            continue
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[ra] = rb
            carved[e] = True
    return carved


def test_boruvka_equals_sequential_kruskal():
    rows, cols = 6, 9
    n = 48
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    kr = np.array(jax.random.randint(jax.random.PRNGKey(1), (n,), 1, rows + 1))
    kc = np.array(jax.random.randint(jax.random.PRNGKey(2), (n,), 1, cols + 1))
    kr[0], kc[0] = rows, cols

    @jax.jit
    @jax.vmap
    def gen(key, a, b):
        order = mazegen.wall_order(key, rows, cols)
        return order, mazegen.spanning_tree(order, a, b, rows, cols)

    orders, carved = map(np.asarray, gen(keys, jnp.asarray(kr), jnp.asarray(kc)))
    for i in range(n):
        ref = kruskal_reference(orders[i], int(kr[i]), int(kc[i]), rows, cols)
        assert np.array_equal(ref, carved[i]), i
        assert carved[i].sum() == kr[i] * kc[i] - 1  # a spanning tree of the used nodes


def test_orders_are_permutations_and_differ_per_key():
    a = np.asarray(mazegen.wall_order(jax.random.PRNGKey(0), 5, 5))
    b = np.asarray(mazegen.wall_order(jax.random.PRNGKey(1), 5, 5))
    assert sorted(a.tolist()) == list(range(40)) and not np.array_equal(a, b)


def test_place_and_helpers():
    cells = jnp.ones((3, 3), bool)
    out = np.asarray(mazegen.place(cells, 4, 3, (8, 8)))
    assert out.sum() == 9 and out[4:7, 3:6].all()
    clipped = np.asarray(mazegen.place(cells, 6, 6, (8, 8)))
    assert clipped.sum() == 4
    free = jnp.zeros((5, 5), bool).at[2, 1:4].set(True).at[1:4, 2].set(True)
    assert int(mazegen.neighbour_count(free)[2, 2]) == 4 and int(mazegen.neighbour_count(free)[2, 1]) == 1
    picks = jax.vmap(lambda k: mazegen.random_cell(k, free))(jax.random.split(jax.random.PRNGKey(0), 200))
    assert bool(jnp.all(free[picks[:, 0], picks[:, 1]])) and len({tuple(p) for p in np.asarray(picks)}) == 5
