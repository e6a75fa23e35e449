"""Extension points of the training core. Every method of the thesis is one of these, plugged
into :mod:`jaxrl_gen.algos.core` without copying PPO:

* :class:`LossTerm` (a): an extra loss with optional parameters and optimiser of its own
  (DrAC's regulariser, IDAAC's advantage head and order discriminator, PPG's auxiliary loss).
* :class:`IntrinsicReward` (b): a bonus computed from the rollout by a module with its own
  training step and optional per-env episodic state carried through the rollout (RIDE, ICM, RND,
  counts).
* observation transforms (c): ``fn(key, obs) -> obs`` applied to minibatch observations inside
  the loss (RAD-style data augmentation); registered in :data:`OBS_TRANSFORMS`.
* separate policy/value networks on their own schedules (d) and recurrent policies (e) are
  configuration of :class:`~jaxrl_gen.algos.core.Trainer` (``separate_value``, ``value_epochs``,
  ``value_every``, ``cell``); V-trace beside GAE (f) is ``advantage="vtrace"``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import jax
import jax.numpy as jnp
import optax


@dataclass
class LossContext:
    """What a loss term sees for one minibatch.

    ``forward(obs)`` re-applies the agent network (current ``params``) to other observations with
    the minibatch's carries and resets, returning a ``NetOutput`` (used e.g. on augmented obs).
    """

    params: Any
    batch: dict[str, jax.Array]
    out: Any
    dist: Any
    hp: Any
    key: jax.Array
    forward: Callable[[Any, jax.Array], Any]
    net: Any
    update: jax.Array


class LossTerm:
    """An extra loss. ``loss`` returns ``(agent_term, own_term, metrics)``.

    ``agent_term`` is added to the agent's loss and differentiated with respect to the network
    parameters only; ``own_term`` is differentiated with respect to this term's own parameters
    only (made by ``init``, updated by ``optimizer``). Either may be ``0.0``. ``phases`` names the
    core's update phases ("joint", "policy", "value") the term takes part in; ``coefs`` the traced
    coefficients it reads from ``hp.coefs`` (a configuration naming any other is refused before compiling).
    """

    name: str = "term"
    phases: tuple[str, ...] = ("joint", "policy")
    coefs: tuple[str, ...] = ()

    def init(self, key: jax.Array, net: Any, obs: jax.Array) -> Any:
        return None

    def optimizer(self, hp: Any) -> optax.GradientTransformation:
        return optax.identity()

    def loss(self, ctx: LossContext, own: Any) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
        raise NotImplementedError


@dataclass
class Transition:
    """One rollout step seen by an intrinsic module inside the rollout scan (batched over envs).

    ``next_obs`` is the observation that followed in the same episode (the final observation if
    the episode ended) and ``next_env_state`` its state; ``first_obs`` and ``env_state`` are what
    the env continues from (a new episode's first observation and state where ``done``).
    """

    obs: jax.Array
    action: jax.Array
    next_obs: jax.Array
    done: jax.Array
    first_obs: jax.Array
    env_state: Any
    next_env_state: Any = None


class IntrinsicReward:
    """An exploration bonus. Life cycle per update:

    1. ``on_step`` inside the rollout scan, carrying per-env ``episodic`` state (e.g. episodic
       counts) and returning per-step features stored in the trajectory under ``name``;
    2. ``reward(state, traj)`` -> ``[T, N]`` bonus, added as ``int_coef * bonus``;
    3. ``update(state, traj, hp, key)`` -> ``(state, metrics)``: the module's own training step;
       ``traj["int_reward"][name]`` holds the bonus of step 2 (for statistics).

    ``coefs`` names the traced coefficients it reads from ``hp.coefs`` (as :class:`LossTerm`'s).
    """

    name: str = "intrinsic"
    coefs: tuple[str, ...] = ()

    def init(self, key: jax.Array, obs: jax.Array, num_actions: int) -> Any:
        return None

    def init_episodic(self, num_envs: int, obs: jax.Array, env_state: Any) -> Any:
        return ()

    def on_step(self, state: Any, episodic: Any, tr: Transition) -> tuple[Any, dict[str, jax.Array]]:
        return episodic, {}

    def reward(self, state: Any, traj: dict[str, Any]) -> jax.Array:
        raise NotImplementedError

    def update(self, state: Any, traj: dict[str, Any], hp: Any, key: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        return state, {}


def _identity(key: jax.Array, obs: jax.Array) -> jax.Array:
    return obs


def _gaussian_noise(key: jax.Array, obs: jax.Array) -> jax.Array:
    """Additive N(0, 0.1^2) noise for vector observations (a minimal RAD-style transform)."""
    return obs + 0.1 * jax.random.normal(key, obs.shape, jnp.float32)


#: name -> ``fn(key, obs) -> obs``; image augmentations (crop, cutout, ...) register here too.
OBS_TRANSFORMS: dict[str, Callable[[jax.Array, jax.Array], jax.Array]] = {
    "none": _identity,
    "gaussian_noise": _gaussian_noise,
}
