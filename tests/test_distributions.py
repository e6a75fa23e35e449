"""The action distributions: checked against distrax (the reference they replace) and closed forms."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxrl_gen.distributions import Categorical, DiagGaussian
from jaxrl_gen.envs.spaces import Box, Discrete
from jaxrl_gen.networks import ActorCritic, NetConfig

SHAPES = [(5,), (4, 5), (2, 3, 5)]


def _logits(shape, seed=0):
    lg = 3 * jax.random.normal(jax.random.PRNGKey(seed), shape)
    return lg.at[..., 2].set(-jnp.inf)  # an impossible action


@pytest.mark.parametrize("shape", SHAPES)
def test_categorical_matches_distrax(shape):
    distrax = pytest.importorskip("distrax")
    lg, lg2 = _logits(shape), jax.random.normal(jax.random.PRNGKey(1), shape)
    ref, ours = distrax.Categorical(logits=lg), Categorical.from_logits(lg)
    for s in range(4):
        key = jax.random.PRNGKey(10 + s)
        np.testing.assert_array_equal(ours.sample(seed=key), ref.sample(seed=key))
    assert ours.sample(seed=key).dtype == jnp.int32
    for a in (0, 2, 4):
        v = jnp.full(shape[:-1], a)
        np.testing.assert_array_equal(ours.log_prob(v), ref.log_prob(v))
    np.testing.assert_allclose(ours.entropy(), ref.entropy(), rtol=1e-6)
    np.testing.assert_array_equal(ours.mode(), ref.mode())
    # the loss's gradients, bit for bit: what keeps training runs those made with distrax
    loss = lambda make: lambda lg: (make(lg).log_prob(jnp.zeros(shape[:-1], int)) + 0.01 * make(lg).entropy()).sum()
    lg_masked = lg2.at[..., 3].set(-jnp.inf)
    np.testing.assert_array_equal(jax.grad(loss(Categorical.from_logits))(lg_masked),
                                  jax.grad(loss(lambda x: distrax.Categorical(logits=x)))(lg_masked))
    np.testing.assert_allclose(ours.kl_divergence(Categorical.from_logits(lg2)),
                               ref.kl_divergence(distrax.Categorical(logits=lg2)), rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("shape", SHAPES)
def test_diag_gaussian_matches_distrax(shape):
    distrax = pytest.importorskip("distrax")
    k1, k2, k3, k4 = jax.random.split(jax.random.PRNGKey(2), 4)
    loc, scale = jax.random.normal(k1, shape), jnp.exp(jax.random.normal(k2, shape))
    loc2, scale2 = jax.random.normal(k3, shape), jnp.exp(jax.random.normal(k4, shape))
    ref, ours = distrax.MultivariateNormalDiag(loc, scale), DiagGaussian(loc, scale)
    key = jax.random.PRNGKey(7)
    x = ours.sample(seed=key)
    np.testing.assert_array_equal(x, ref.sample(seed=key))
    np.testing.assert_allclose(ours.log_prob(x), ref.log_prob(x), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(ours.entropy(), ref.entropy(), rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(ours.kl_divergence(DiagGaussian(loc2, scale2)),
                               ref.kl_divergence(distrax.MultivariateNormalDiag(loc2, scale2)), rtol=1e-5)
    np.testing.assert_array_equal(ours.mode(), loc)


def test_categorical_closed_forms_and_gradients():
    d = Categorical.from_logits(jnp.log(jnp.array([0.5, 0.25, 0.25, 0.0])))
    np.testing.assert_allclose(d.probs, [0.5, 0.25, 0.25, 0.0], atol=1e-7)
    np.testing.assert_allclose(d.entropy(), 1.5 * math.log(2), rtol=1e-6)
    np.testing.assert_allclose(d.log_prob(jnp.array([0, 1, 3, -1, 4])),
                               [math.log(0.5), math.log(0.25), -np.inf, -np.inf, -np.inf])
    assert d.kl_divergence(d) == 0.0
    # an impossible action adds nothing to the entropy, and no NaN to its gradient
    g = jax.grad(lambda lg: Categorical.from_logits(lg).entropy())(jnp.array([1.0, 0.0, -jnp.inf]))
    assert np.all(np.isfinite(g)) and g[2] == 0.0
    # the policy gradient of log p(a) is onehot(a) - p
    lg = jnp.array([0.3, -1.0, 2.0])
    g = jax.grad(lambda lg: Categorical.from_logits(lg).log_prob(jnp.array(1)))(lg)
    np.testing.assert_allclose(g, jnp.eye(3)[1] - jax.nn.softmax(lg), rtol=1e-6)
    # samples follow the probabilities
    draws = jax.vmap(lambda k: d.sample(seed=k))(jax.random.split(jax.random.PRNGKey(0), 20000))
    np.testing.assert_allclose(np.bincount(np.asarray(draws), minlength=4) / 20000, [0.5, 0.25, 0.25, 0.0], atol=0.015)


def test_diag_gaussian_closed_forms():
    d = DiagGaussian(jnp.array([0.0, 1.0]), jnp.array([1.0, 2.0]))
    x = jnp.array([0.5, -1.0])
    want = sum(-0.5 * ((xi - m) / s) ** 2 - math.log(s) - 0.5 * math.log(2 * math.pi)
               for xi, m, s in zip([0.5, -1.0], [0.0, 1.0], [1.0, 2.0]))
    np.testing.assert_allclose(d.log_prob(x), want, rtol=1e-6)
    np.testing.assert_allclose(d.entropy(), sum(0.5 * math.log(2 * math.pi * math.e * s * s) for s in [1.0, 2.0]), rtol=1e-6)
    np.testing.assert_allclose(d.kl_divergence(d), 0.0, atol=1e-7)
    other = DiagGaussian(jnp.zeros(2), jnp.ones(2))
    want_kl = sum(math.log(1 / s) + (s * s + m * m) / 2 - 0.5 for m, s in zip([0.0, 1.0], [1.0, 2.0]))
    np.testing.assert_allclose(d.kl_divergence(other), want_kl, rtol=1e-6)


def test_distributions_are_pytrees_through_jit_and_the_network_head():
    """They cross jit boundaries, and the network's ``dist`` builds the right one per action space."""
    d = jax.jit(lambda lg: Categorical.from_logits(lg))(jnp.zeros((3, 4)))
    assert isinstance(d, Categorical) and d.logits.shape == (3, 4)
    obs = jnp.zeros((2, 3))
    for space, kind in ((Discrete(4), Categorical), (Box(-1.0, 1.0, (2,)), DiagGaussian)):
        net = ActorCritic(NetConfig(torso="mlp", hidden=(8,)), space)
        params = net.init(jax.random.PRNGKey(0), obs)
        _, out = net.apply(params, net.initial_carry(2), obs, jnp.zeros(2, bool))
        dist = net.dist(out.dist_params)
        assert isinstance(dist, kind)
        a = dist.sample(seed=jax.random.PRNGKey(1))
        assert a.shape == ((2,) if kind is Categorical else (2, 2))
        assert dist.log_prob(a).shape == (2,) and np.all(np.isfinite(dist.log_prob(a)))
