"""Observation and action spaces (gymnax-style, minimal and jit-friendly)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp


@dataclass(frozen=True)
class Discrete:
    """Integer actions/observations in ``[0, n)``."""

    n: int
    dtype: Any = jnp.int32

    @property
    def shape(self) -> tuple[int, ...]:
        return ()

    def sample(self, key: jax.Array) -> jax.Array:
        return jax.random.randint(key, (), 0, self.n, dtype=self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        return jnp.logical_and(x >= 0, x < self.n)


@dataclass(frozen=True)
class Box:
    """A box ``[low, high]`` of a fixed shape and dtype."""

    low: float
    high: float
    shape: tuple[int, ...]
    dtype: Any = jnp.float32

    def sample(self, key: jax.Array) -> jax.Array:
        if jnp.issubdtype(self.dtype, jnp.integer):
            return jax.random.randint(key, self.shape, int(self.low), int(self.high) + 1).astype(self.dtype)
        low = jnp.maximum(jnp.asarray(self.low, jnp.float32), -1e6)
        high = jnp.minimum(jnp.asarray(self.high, jnp.float32), 1e6)
        return jax.random.uniform(key, self.shape, jnp.float32, low, high).astype(self.dtype)

    def contains(self, x: jax.Array) -> jax.Array:
        ok = jnp.logical_and(jnp.all(x >= self.low), jnp.all(x <= self.high))
        return jnp.logical_and(ok, x.shape == self.shape)
