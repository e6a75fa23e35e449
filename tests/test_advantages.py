import numpy as np
import jax.numpy as jnp

from jaxrl_gen.algos.advantages import gae, vtrace


def np_gae(r, v, nv, term, done, gamma, lam):
    T, N = r.shape
    adv = np.zeros((T, N))
    last = np.zeros(N)
    for t in reversed(range(T)):
        delta = r[t] + gamma * (1 - term[t]) * nv[t] - v[t]
        last = delta + gamma * lam * (1 - done[t]) * last
        adv[t] = last
    return adv, adv + v


def np_vtrace(r, v, nv, term, done, log_rhos, gamma, lam, rho_bar, c_bar):
    T, N = r.shape
    rho = np.exp(log_rhos)
    crho, cs = np.minimum(rho_bar, rho), lam * np.minimum(c_bar, rho)
    vs = np.zeros((T, N))
    for n in range(N):
        acc = 0.0
        for t in reversed(range(T)):
            delta = crho[t, n] * (r[t, n] + gamma * (1 - term[t, n]) * nv[t, n] - v[t, n])
            acc = delta + gamma * (1 - done[t, n]) * cs[t, n] * acc
            vs[t, n] = v[t, n] + acc
    pg = np.zeros((T, N))
    for t in range(T):
        for n in range(N):
            nxt = nv[t, n] if (done[t, n] or t == T - 1) else vs[t + 1, n]
            pg[t, n] = crho[t, n] * (r[t, n] + gamma * (1 - term[t, n]) * nxt - v[t, n])
    return vs, pg


def _data(seed=0, T=12, N=3):
    rng = np.random.default_rng(seed)
    r = rng.normal(size=(T, N))
    v = rng.normal(size=(T, N))
    nv = rng.normal(size=(T, N))
    term = rng.random((T, N)) < 0.15
    trunc = (rng.random((T, N)) < 0.15) & ~term
    return r, v, nv, term.astype(float), (term | trunc).astype(float), trunc


def test_gae_matches_numpy_reference():
    r, v, nv, term, done, _ = _data()
    adv, ret = gae(*(jnp.asarray(x, jnp.float32) for x in (r, v, nv, term, done)), 0.97, 0.9)
    ref_adv, ref_ret = np_gae(r, v, nv, term, done, 0.97, 0.9)
    np.testing.assert_allclose(adv, ref_adv, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ret, ref_ret, rtol=1e-5, atol=1e-5)


def test_gae_bootstraps_through_truncation_not_termination():
    # one step, reward 0, next value 1: truncation bootstraps gamma * 1, termination gives 0
    r, v, nv = (jnp.zeros((1, 2)), jnp.zeros((1, 2)), jnp.ones((1, 2)))
    term = jnp.array([[1.0, 0.0]])
    done = jnp.array([[1.0, 1.0]])
    adv, _ = gae(r, v, nv, term, done, 0.9, 0.95)
    np.testing.assert_allclose(adv, [[0.0, 0.9]], atol=1e-6)


def test_vtrace_matches_numpy_reference():
    r, v, nv, term, done, _ = _data(1)
    log_rhos = np.random.default_rng(2).normal(scale=0.5, size=r.shape)
    args = [jnp.asarray(x, jnp.float32) for x in (r, v, nv, term, done, log_rhos)]
    vs, pg = vtrace(*args, 0.99, 0.95, 1.0, 1.0)
    ref_vs, ref_pg = np_vtrace(r, v, nv, term, done, log_rhos, 0.99, 0.95, 1.0, 1.0)
    np.testing.assert_allclose(vs, ref_vs, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(pg, ref_pg, rtol=1e-4, atol=1e-4)


def test_vtrace_on_policy_equals_lambda_returns():
    # with pi == mu and rho-bar = c-bar = 1, V-trace targets are GAE(lambda) returns
    r, v, nv, term, done, _ = _data(3)
    args = [jnp.asarray(x, jnp.float32) for x in (r, v, nv, term, done)]
    vs, _ = vtrace(*args, jnp.zeros_like(args[0]), 0.99, 0.9)
    _, ret = gae(*args, 0.99, 0.9)
    np.testing.assert_allclose(vs, ret, rtol=1e-5, atol=1e-5)
