"""Exploration bonuses of the RIDE chapter (thesis ch. 5) as :class:`IntrinsicReward` modules.

One module, :class:`ExplorationBonus`, covers every method; ``kind`` picks the reward
(``s`` = observation at t, ``s'`` = the next observation of the same episode, the final one where
the episode ended; ``phi`` = the learned state embedding):

==========================  ===================================================================
``ride``                    ``||phi(s') - phi(s)||_2 / sqrt(N_ep(s'))``
``no_episodic_counts``      ``||phi(s') - phi(s)||_2``
``only_episodic_counts``    ``1 / sqrt(N_ep(s'))``
``count``                   ``1 / sqrt(N(s'))`` with counts over all of training (hashed table)
``icm``                     ``||f_fw(phi(s), a) - phi(s')||_2`` (forward-model error)
``rnd``                     ``||pred(s') - target(s')||_2`` with a frozen random ``target``
==========================  ===================================================================

``phi`` (RIDE, ICM, the ablations) is trained only by its forward loss (coef ``fwd_coef``, 10) and
inverse loss (``inv_coef``, 0.1) with its own RMSProp; RND's predictor by ``rnd_coef`` (0.1) x its
error. Losses are summed over time and averaged over envs, and each model's gradient is clipped
separately (``int_max_grad_norm``, 40), as in the original code. The policy's loss never reaches
these parameters: they live in the module state, outside the agent's parameter groups.

Counts key on the environment's full state when it has one (``env.full_obs(state)``: MiniGrid's
fully observed grid, agent position and direction, door states and objects, as the original's
``frame``), else on the observation. A key is two independent 32-bit universal hashes of the
encoding: for two different states each hash collides with probability <= 2^-25 (byte-valued
differences), so a pair collides with probability <= 2^-50 — over a 1e8-frame run with <= 577
states per episode that is an expected < 1e-4 wrong episodic counts. Episodic counts are exact up
to that: a per-env table of the episode's distinct keys (``max_steps + 1`` rows), cleared when the
episode ends; an episode's first state is not counted (the original counts it in the previous
episode's dictionary). Training-lifetime counts (``count``) use a direct-mapped table of ``2^count_table_bits``
buckets: a state that lands in a bucket holding another evicts it and counts from 1, and the
module reports how often that happens (``count/collision_rate``: steps whose bucket held a
different state). Every module also logs ``<bonus>/episodic_factor``, the mean ``1/sqrt(N_ep(s'))``
per step, and RIDE ``ride/impact``, the mean ``||phi(s') - phi(s)||``, the two factors of its reward.
The embedding's models (RIDE, ICM and the ablations) log their losses, ``inverse_accuracy``, the accuracy a blind
guess of the rollout's commonest action scores (``inverse_prior_accuracy``: the inverse model's accuracy counts
the policy's own action frequencies too) and the embedding's scale (``embed_norm``, the mean ``||phi(s)||``).

Traced coefficients (``--coefs``): ``fwd_coef``, ``inv_coef``, ``rnd_coef``, ``int_lr`` (1e-4),
``int_max_grad_norm`` (40), and ``fwd_target_grad`` (1): the share of the forward loss's gradient that reaches the
embedding through its target ``phi(s')``. The original's is 1; 0 stops that gradient (the loss and its gradient
through ``phi(s)`` and the forward model are unchanged), which removes the forward loss's direct pull towards an
embedding that does not move, so RIDE's impact cannot shrink by that path; not the original's, a diagnostic.
Several bonuses can share one program (``bonus = "ride+icm"``: one module each, the traced ``bonus_pick``
choosing the reward each run learns from and ``int_coef_NAME`` its scale; see ``Trainer._bonus_pick``).
Deliberate difference from the original: at an episode's end ``s'`` is the true final state, not the next
episode's first frame (the original's actors auto-reset before the bonus is computed).
"""

from __future__ import annotations

from typing import Any, Callable

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxrl_gen.algos.core import global_norm, nanmean
from jaxrl_gen.algos.plugins import IntrinsicReward, Transition
from jaxrl_gen.config import BONUS_COEFS, BONUSES, bonus_parts
from jaxrl_gen.networks import StridedConv3x3
#: the thesis's methods and ablations as configuration (Fig. 5.3, 5.4): name -> options
METHODS: dict[str, dict[str, Any]] = {
    "ride": {"bonus": "ride"},
    "count": {"bonus": "count"},
    "rnd": {"bonus": "rnd"},
    "icm": {"bonus": "icm"},
    "impala": {"bonus": "none"},
    "only_episodic_counts": {"bonus": "only_episodic_counts"},
    "no_episodic_counts": {"bonus": "no_episodic_counts"},
    "no_entropy_no_episodic_counts": {"bonus": "no_episodic_counts", "ent_coef": 0.0},
}
DEFAULT_COEFS = {name: default for name, (default, _) in BONUS_COEFS.items()}
#: MiniGrid's action names (Tables 5.1 and 5.2 report the bonus per action)
ACTION_NAMES = ("left", "right", "forward", "pickup", "drop", "toggle", "done")
_EMBED = ("ride", "icm", "no_episodic_counts")
_EPISODIC = ("ride", "only_episodic_counts")


# ------------------------------------------------------------------------- state keys
def _coefficients(dim: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(1, 2**32, dim, dtype=np.uint64).astype(np.uint32)


def hash_keys(x: jax.Array, batch_dims: int = 1) -> jax.Array:
    """``[..., 2]`` uint32 keys of integer arrays (the trailing dims after ``batch_dims`` are one
    state): two independent random linear hashes mod 2^32 of the values."""
    flat = x.reshape(x.shape[:batch_dims] + (-1,)).astype(jnp.uint32)
    dim = flat.shape[-1]
    a, b = (jnp.asarray(_coefficients(dim, s)) for s in (0x5EED1, 0x5EED2))
    h1 = jnp.sum(flat * a, axis=-1, dtype=jnp.uint32)
    h2 = jnp.sum(flat * b, axis=-1, dtype=jnp.uint32)
    return jnp.stack([h1, h2], -1)


def base_state(state: Any) -> Any:
    """The environment's own state inside wrapper states (``.env_state`` chains)."""
    while hasattr(state, "env_state"):
        state = state.env_state
    return state


def key_function(env: Any) -> Callable[[Any, jax.Array], jax.Array]:
    """``fn(env_state_batch, obs_batch) -> [N, 2]`` keys: the full state if the env has one."""
    if hasattr(env, "full_obs"):
        full = jax.vmap(env.full_obs)
        return lambda state, obs: hash_keys(full(base_state(state)))
    return lambda state, obs: hash_keys(obs)


# ------------------------------------------------------------------------- count tables
def episodic_init(num_envs: int, rows: int) -> dict[str, jax.Array]:
    return {"keys": jnp.zeros((num_envs, rows, 2), jnp.uint32), "counts": jnp.zeros((num_envs, rows), jnp.int32),
            "size": jnp.zeros(num_envs, jnp.int32)}


def episodic_visit(table: dict[str, jax.Array], keys: jax.Array, done: jax.Array) -> tuple[dict[str, jax.Array], jax.Array, jax.Array]:
    """Count a visit of ``keys`` ``[N, 2]`` in each env's episode table; returns the table (cleared
    where ``done``), the count after the visit ``[N]`` and the distinct states so far ``[N]``."""
    rows = table["keys"].shape[1]
    used = jnp.arange(rows)[None, :] < table["size"][:, None]
    match = jnp.all(table["keys"] == keys[:, None, :], -1) & used
    found = jnp.any(match, 1)
    idx = jnp.where(found, jnp.argmax(match, 1), jnp.minimum(table["size"], rows - 1))
    hot = jnp.arange(rows)[None, :] == idx[:, None]
    counts = jnp.where(hot, jnp.where(found[:, None], table["counts"] + 1, 1), table["counts"])
    new_keys = jnp.where((hot & ~found[:, None])[..., None], keys[:, None, :], table["keys"])
    size = jnp.where(found, table["size"], jnp.minimum(table["size"] + 1, rows))
    n = jnp.sum(jnp.where(hot, counts, 0), 1)
    out = {"keys": new_keys, "counts": jnp.where(done[:, None], 0, counts), "size": jnp.where(done, 0, size)}
    return out, n, size


def global_init(bits: int) -> dict[str, jax.Array]:
    return {"counts": jnp.zeros(2**bits, jnp.int32), "tags": jnp.zeros(2**bits, jnp.uint32)}


def bucket_of(keys: jax.Array, size: int) -> jax.Array:
    """Bucket of each key ``[N, 2]`` in a lifetime table of ``size`` (a power of 2): the top bits
    of the first hash."""
    bits = int(np.log2(size))
    return (keys[:, 0] >> (32 - bits)).astype(jnp.int32) if bits else jnp.zeros(keys.shape[0], jnp.int32)


def global_visit(table: dict[str, jax.Array], keys: jax.Array,
                 mask: jax.Array | None = None) -> tuple[dict[str, jax.Array], jax.Array, jax.Array]:
    """Count visits of ``keys`` ``[N, 2]`` in the training-lifetime table, a direct-mapped cache:
    bucket = top bits of the first hash, tag = the second. A bucket holds one state; a visit by
    another state evicts it and its count restarts, so a count is never another state's (an
    evicted state that comes back counts from 1 again: on procedurally generated levels, where
    nearly every state is new, that errs toward the original's exact count of 1, where shared
    counts would grow without bound and starve the bonus). Visits of one bucket in one step all
    count; if they are of different states the bucket keeps the largest tag (rare; deterministic).
    Returns the table, each key's count after this step's visits, and whether its bucket held
    another state (``count/collision_rate``). Keys where ``mask`` is False leave the table alone."""
    size = table["counts"].shape[0]
    bucket = bucket_of(keys, size)
    if mask is not None:
        bucket = jnp.where(mask, bucket, size)  # out of range: dropped by the scatters below
    old_c = table["counts"].at[bucket].get(mode="fill", fill_value=0)
    old_t = table["tags"].at[bucket].get(mode="fill", fill_value=0)
    clash = (old_c > 0) & (old_t != keys[:, 1])  # False where masked: the fill reads count 0
    # every scatter takes the old entries as inputs, so XLA reads them before updating the tables in
    # place; min/max resolve several visits of one bucket in one step the same way on every backend
    counts = table["counts"].at[bucket].min(jnp.where(clash, 0, old_c), mode="drop")
    counts = counts.at[bucket].add(1, mode="drop")
    tags = table["tags"].at[bucket].min(jnp.where(clash, jnp.uint32(0), old_t), mode="drop")
    tags = tags.at[bucket].max(keys[:, 1], mode="drop")
    n = counts.at[bucket].get(mode="fill", fill_value=0)
    return {"counts": counts, "tags": tags}, n, clash


# ------------------------------------------------------------------------- networks
#: the original's initialisers (``src/models.py``): orthogonal weights with ReLU's gain sqrt(2) for the
#: convolutions and hidden layers, gain 1 for the output layers; biases zero (flax's default)
_HIDDEN_INIT = nn.initializers.orthogonal(np.sqrt(2))
_OUT_INIT = nn.initializers.orthogonal(1.0)


class StateEmbedding(nn.Module):
    """RIDE's MiniGrid state embedding: obs / 255, 3 x [conv 3x3 stride 2 pad 1, ELU], 32-32-128
    channels (7x7 -> 1x1), flattened (128-d for MiniGrid's view)."""

    channels: tuple[int, ...] = (32, 32, 128)

    @nn.compact
    def __call__(self, obs: jax.Array) -> jax.Array:
        x = obs.astype(jnp.float32) / 255.0
        if x.ndim == 2:
            x = x[..., None, None]
        for i, c in enumerate(self.channels):
            x = nn.elu(StridedConv3x3(c, _HIDDEN_INIT, name=f"Conv_{i}")(x))
        return x.reshape((x.shape[0], -1))


class ForwardModel(nn.Module):
    """``[phi(s), one_hot(a)] -> 256 ReLU -> dim``: the predicted next embedding."""

    dim: int
    num_actions: int

    @nn.compact
    def __call__(self, phi: jax.Array, action: jax.Array) -> jax.Array:
        x = jnp.concatenate([phi, jax.nn.one_hot(action, self.num_actions)], -1)
        return nn.Dense(self.dim, kernel_init=_OUT_INIT)(nn.relu(nn.Dense(256, kernel_init=_HIDDEN_INIT)(x)))


class InverseModel(nn.Module):
    """``[phi(s), phi(s')] -> 256 ReLU -> action logits``."""

    num_actions: int

    @nn.compact
    def __call__(self, phi: jax.Array, phi_next: jax.Array) -> jax.Array:
        x = jnp.concatenate([phi, phi_next], -1)
        return nn.Dense(self.num_actions, kernel_init=_OUT_INIT)(nn.relu(nn.Dense(256, kernel_init=_HIDDEN_INIT)(x)))


def _flat(x: jax.Array) -> jax.Array:
    return x.reshape((-1,) + x.shape[2:])


def _episodic_factor(feats: dict[str, jax.Array]) -> jax.Array:
    """``1/sqrt(N_ep(s'))``: the episodic-count factor of RIDE's and OnlyEpisodicCounts' rewards."""
    return jax.lax.rsqrt(feats["episodic_count"])


def _coef(hp: Any, name: str) -> jax.Array:
    return hp.coefs.get(name, jnp.float32(DEFAULT_COEFS[name]))


# ------------------------------------------------------------------------- the module
class ExplorationBonus(IntrinsicReward):
    """Every bonus of the table in the module docstring; see there for the definitions."""

    def __init__(self, kind: str, env: Any, env_params: Any, count_table_bits: int = 22):
        if kind not in BONUSES or kind == "none":
            from jaxrl_gen.envs.registry import unknown

            raise unknown("exploration bonus", kind, list(BONUSES[1:]))
        self.kind = kind
        self.name = kind
        self.rows = int(env_params.max_steps) + 1
        self.bits = count_table_bits
        self.key_fn = key_function(env)
        self.embed = StateEmbedding()
        self.num_actions = int(env.action_space(env_params).n)

    def init(self, key: jax.Array, obs: jax.Array, num_actions: int) -> Any:
        """ride/icm/no_episodic_counts learn phi + forward + inverse models; rnd a predictor of a
        frozen random target; the count-based bonuses have no parameters."""
        k_embed, k_fw, k_inv, k_target = jax.random.split(key, 4)
        one = obs[:1]
        state: dict[str, Any] = {}
        if self.kind in _EMBED or self.kind == "rnd":
            phi_params = self.embed.init(k_embed, one)
            if self.kind == "rnd":
                params = {"predictor": phi_params}
                state["target"] = self.embed.init(k_target, one)
            else:
                phi = jnp.zeros((1, self.embed.apply(phi_params, one).shape[-1]))
                params = {"embed": phi_params,
                          "forward": ForwardModel(phi.shape[-1], num_actions).init(k_fw, phi, jnp.zeros(1, jnp.int32)),
                          "inverse": InverseModel(num_actions).init(k_inv, phi, phi)}
            state["params"] = params
            state["opt_state"] = self._optimizer().init(params)
        return state

    def _optimizer(self) -> optax.GradientTransformation:
        """RMSProp (alpha 0.99, eps 1e-5), each model's gradient clipped on its own; the learning
        rate and clip norm are traced and applied in :meth:`update`."""
        return optax.scale_by_rms(decay=0.99, eps=1e-5, eps_in_sqrt=False)

    def init_episodic(self, num_envs: int, obs: jax.Array, env_state: Any) -> Any:
        ep: dict[str, Any] = {"visits": episodic_init(num_envs, self.rows)}
        if self.kind == "count":
            ep["lifetime"] = global_init(self.bits)
        return ep

    def on_step(self, state: Any, episodic: Any, tr: Transition) -> tuple[Any, dict[str, jax.Array]]:
        keys = self.key_fn(tr.next_env_state, tr.next_obs)
        visits, n_ep, distinct = episodic_visit(episodic["visits"], keys, tr.done)
        out = {"visits": visits}
        feats = {"episodic_count": n_ep.astype(jnp.float32), "distinct": distinct}
        if self.kind == "count":
            out["lifetime"], n, clash = global_visit(episodic["lifetime"], keys)
            feats["count"] = n.astype(jnp.float32)
            feats["clash"] = clash
        return out, feats

    # ------------------------------------------------------------------ rewards and losses
    def _phi(self, params: Any, obs: jax.Array) -> jax.Array:
        return self.embed.apply(params["embed"], obs)

    def reward(self, state: Any, traj: dict[str, Any]) -> jax.Array:
        feats = traj["intrinsic"][self.name]
        T, N = traj["action"].shape[:2]
        if self.kind == "only_episodic_counts":
            return _episodic_factor(feats)
        if self.kind == "count":
            return jax.lax.rsqrt(feats["count"])
        obs, nxt = _flat(traj["raw_obs"]), _flat(traj["next_obs"])
        p = jax.lax.stop_gradient(state["params"])
        if self.kind == "rnd":
            err = self.embed.apply(p["predictor"], nxt) - self.embed.apply(state["target"], nxt)
            return jnp.linalg.norm(err, axis=-1).reshape(T, N)
        phi, phi_next = self._phi(p, obs), self._phi(p, nxt)
        if self.kind == "icm":
            dim = phi.shape[-1]
            pred = ForwardModel(dim, self.num_actions).apply(p["forward"], phi, _flat(traj["action"]))
            return jnp.linalg.norm(pred - phi_next, axis=-1).reshape(T, N)
        impact = jnp.linalg.norm(phi_next - phi, axis=-1).reshape(T, N)
        if self.kind == "ride":
            return impact * _episodic_factor(feats)
        return impact

    def losses(self, params: Any, state: Any, traj: dict[str, Any], hp: Any) -> tuple[jax.Array, dict[str, jax.Array]]:
        """The models' training loss on a rollout (sum over time of the mean over envs)."""
        T, N = traj["action"].shape[:2]
        nxt = _flat(traj["next_obs"])
        per_t = lambda x: x.reshape(T, N).mean(1).sum()
        if self.kind == "rnd":
            err = self.embed.apply(params["predictor"], nxt) - jax.lax.stop_gradient(
                self.embed.apply(state["target"], nxt))
            loss = per_t(jnp.linalg.norm(err, axis=-1))
            return _coef(hp, "rnd_coef") * loss, {"rnd_loss": loss}
        action = _flat(traj["action"])
        phi, phi_next = self._phi(params, _flat(traj["raw_obs"])), self._phi(params, nxt)
        dim = phi.shape[-1]
        pred = ForwardModel(dim, self.num_actions).apply(params["forward"], phi, action)
        g = _coef(hp, "fwd_target_grad")
        target = phi_next - (1.0 - g) * (phi_next - jax.lax.stop_gradient(phi_next))  # value phi', gradient g
        fwd = per_t(jnp.linalg.norm(pred - target, axis=-1))
        logits = InverseModel(self.num_actions).apply(params["inverse"], phi, phi_next)
        inv = per_t(optax.softmax_cross_entropy_with_integer_labels(logits, action))
        acc = (jnp.argmax(logits, -1) == action).mean()
        total = _coef(hp, "fwd_coef") * fwd + _coef(hp, "inv_coef") * inv
        # what a blind guess of the rollout's commonest action scores (inverse_accuracy above it is what the
        # embedding tells apart), and the embedding's scale: with impact, it tells a shrinking embedding from
        # one turning constant, either of which fades RIDE's bonus
        prior = jax.nn.one_hot(action, self.num_actions).mean(0).max()
        norm = jax.lax.stop_gradient(jnp.linalg.norm(phi, axis=-1).mean())
        return total, {"forward_loss": fwd, "inverse_loss": inv, "inverse_accuracy": acc,
                       "inverse_prior_accuracy": prior, "embed_norm": norm}

    def update(self, state: Any, traj: dict[str, Any], hp: Any, key: jax.Array) -> tuple[Any, dict[str, jax.Array]]:
        feats = traj["intrinsic"][self.name]
        done = traj["done"]
        factor = _episodic_factor(feats)
        metrics = {"distinct_states": nanmean(feats["distinct"].astype(jnp.float32), done),
                   "episodic_factor": jnp.mean(factor)}
        r_int = traj.get("int_reward", {}).get(self.name)
        if r_int is not None and self.kind == "ride":
            metrics["impact"] = jnp.mean(r_int / factor)
        if r_int is not None and traj["action"].ndim == 2:
            for a, name in enumerate(ACTION_NAMES[: self.num_actions]):
                metrics[f"reward_{name}"] = nanmean(r_int, traj["action"] == a)
        if self.kind == "count":
            metrics["collision_rate"] = feats["clash"].mean()
        if "params" not in state:
            return state, metrics
        (_, m), grads = jax.value_and_grad(self.losses, has_aux=True)(state["params"], state, traj, hp)
        clip = _coef(hp, "int_max_grad_norm")
        grads = {k: _clip(g, clip) for k, g in grads.items()}
        updates, opt_state = self._optimizer().update(grads, state["opt_state"])
        lr = _coef(hp, "int_lr")
        params = jax.tree_util.tree_map(lambda p, u: p - lr * u, state["params"], updates)
        metrics.update(m)
        return {**state, "params": params, "opt_state": opt_state}, metrics


def _clip(tree: Any, max_norm: jax.Array) -> Any:
    norm = global_norm(tree)
    scale = jnp.minimum(1.0, max_norm / jnp.maximum(norm, 1e-12))
    return jax.tree_util.tree_map(lambda g: g * scale, tree)


def build_bonus(cfg: Any, env: Any, env_params: Any) -> tuple[IntrinsicReward, ...]:
    """The configured bonuses as a tuple of intrinsic modules (empty for ``bonus = "none"``; several for
    ``"ride+icm"``, of which ``coefs.bonus_pick`` picks each run's, in the core)."""
    return tuple(ExplorationBonus(b, env, env_params, cfg.count_table_bits) for b in bonus_parts(cfg.bonus))
