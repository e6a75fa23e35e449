"""The policy heads' action distributions: categorical (discrete actions) and diagonal Gaussian
(continuous actions), in plain JAX.

They keep the small part of distrax's interface that an actor-critic needs (``sample(seed=...)``,
``log_prob``, ``entropy``, ``mode``, ``kl_divergence``) and draw the same samples from the same key
as ``distrax.Categorical`` and ``distrax.MultivariateNormalDiag``; ``tests/test_distributions.py``
checks them against distrax. With the categorical head, training runs are bit for bit those made
with distrax (checked on MultiRoom with the IMPALA and PPO presets, and on GridNav); the Gaussian's
values agree to float rounding. Owning them removes distrax and its TensorFlow Probability backend
from the install: that backend reads JAX internals that JAX is deprecating. Both are pytrees, so
they cross ``jit``, ``vmap`` and ``scan`` boundaries.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
from flax import struct

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)


@struct.dataclass
class Categorical:
    """A categorical distribution over the last axis of ``logits`` (normalised on construction)."""

    logits: jax.Array

    @classmethod
    def from_logits(cls, logits: jax.Array) -> Categorical:
        return cls(jax.nn.log_softmax(logits, axis=-1))

    @property
    def probs(self) -> jax.Array:
        return jnp.exp(self.logits)

    def sample(self, *, seed: jax.Array) -> jax.Array:
        """One int32 draw per batch element (Gumbel-max, as ``jax.random.categorical``)."""
        return jax.random.categorical(seed, self.logits, axis=-1).astype(jnp.int32)

    def log_prob(self, value: jax.Array) -> jax.Array:
        """``log p(value)`` (``value`` broadcasts against the batch); ``-inf`` outside ``[0, K)``."""
        k = self.logits.shape[-1]
        picked = jnp.sum(jnp.where(jax.nn.one_hot(value, k, dtype=bool), self.logits, 0.0), axis=-1)
        return jnp.where((value >= 0) & (value < k), picked, -jnp.inf)

    def entropy(self) -> jax.Array:
        """``-sum p log p``, with ``0 log 0 = 0`` (and zero gradient there) for impossible actions.

        The logits are normalised once more here, as distrax does. In exact arithmetic that changes
        nothing; in floats it keeps the gradients, and so whole training runs, bit for bit equal to
        those made with the distrax head."""
        logp = jax.nn.log_softmax(self.logits, axis=-1)
        p = jnp.exp(logp)
        return -jnp.sum(jnp.where(p == 0, 0.0, logp) * p, axis=-1)

    def mode(self) -> jax.Array:
        return jnp.argmax(self.logits, axis=-1).astype(jnp.int32)

    def kl_divergence(self, other: Categorical) -> jax.Array:
        """``KL(self || other)``."""
        p = self.probs
        return jnp.sum(jnp.where(p == 0, 0.0, self.logits - other.logits) * p, axis=-1)


@struct.dataclass
class DiagGaussian:
    """A Gaussian with independent coordinates over the last axis (``loc``, ``scale`` > 0)."""

    loc: jax.Array
    scale: jax.Array

    def sample(self, *, seed: jax.Array) -> jax.Array:
        return self.loc + self.scale * jax.random.normal(seed, jnp.shape(self.loc), jnp.result_type(self.loc))

    def log_prob(self, value: jax.Array) -> jax.Array:
        z = (value - self.loc) / self.scale
        return jnp.sum(-0.5 * jnp.square(z) - jnp.log(self.scale) - _HALF_LOG_2PI, axis=-1)

    def entropy(self) -> jax.Array:
        return jnp.sum(0.5 + _HALF_LOG_2PI + jnp.log(self.scale), axis=-1)

    def mode(self) -> jax.Array:
        return self.loc

    def kl_divergence(self, other: DiagGaussian) -> jax.Array:
        """``KL(self || other)``."""
        ratio = jnp.square(self.scale / other.scale)
        diff = jnp.square((self.loc - other.loc) / other.scale)
        return jnp.sum(0.5 * (ratio + diff - 1.0 - jnp.log(ratio)), axis=-1)


Distribution = Categorical | DiagGaussian
