"""Advantage estimators over time-major rollouts ``[T, N]``.

Both bootstrap through truncation but not through termination: ``next_values[t]`` is the value
of the observation that followed step ``t`` in the *same* episode (the final observation when the
episode ended there), ``terminated[t]`` zeroes that bootstrap, and ``done[t]`` (terminated or
truncated) cuts the recursion so no credit flows across an episode boundary. ``terminated`` may be a
share in [0, 1] (the core passes ``1 - truncation_bootstrap`` at truncations, so 1 there treats the time
limit as the original codes do).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def gae(rewards, values, next_values, terminated, done, gamma, lam):
    """Generalised advantage estimation. Returns ``(advantages, returns)``."""
    not_term = 1.0 - terminated.astype(jnp.float32)
    not_done = 1.0 - done.astype(jnp.float32)
    deltas = rewards + gamma * not_term * next_values - values

    def step(carry, x):
        delta, nd = x
        adv = delta + gamma * lam * nd * carry
        return adv, adv

    _, adv = jax.lax.scan(step, jnp.zeros_like(values[0]), (deltas, not_done), reverse=True)
    return adv, adv + values


def vtrace(rewards, values, next_values, terminated, done, log_rhos, gamma, lam=1.0, rho_bar=1.0, c_bar=1.0):
    """V-trace (Espeholt et al., 2018). ``log_rhos = log pi(a|x) - log mu(a|x)``.

    Returns ``(vs, pg_advantages)``: the value targets and the policy-gradient advantages
    ``rho_t (r_t + gamma v_{s+1} - V(x_t))`` with the importance weights clipped at ``rho_bar``.
    ``lam`` is the trace-cutting lambda of the paper (1 in IMPALA).
    """
    rhos = jnp.exp(log_rhos)
    clipped_rhos = jnp.minimum(rho_bar, rhos)
    cs = lam * jnp.minimum(c_bar, rhos)
    not_term = 1.0 - terminated.astype(jnp.float32)
    not_done = 1.0 - done.astype(jnp.float32)
    deltas = clipped_rhos * (rewards + gamma * not_term * next_values - values)

    def step(acc, x):
        delta, c, nd = x
        acc = delta + gamma * nd * c * acc
        return acc, acc

    _, vs_minus_v = jax.lax.scan(step, jnp.zeros_like(values[0]), (deltas, cs, not_done), reverse=True)
    vs = vs_minus_v + values
    # v_{s+1}: the next target within the episode, or the bootstrap value at its end
    vs_next = jnp.concatenate([vs[1:], next_values[-1:]], axis=0)
    vs_next = jnp.where(done, next_values, vs_next)
    pg_adv = clipped_rhos * (rewards + gamma * not_term * vs_next - values)
    return vs, pg_adv
