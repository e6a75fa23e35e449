"""The one shared actor-critic core.

``Trainer(cfg, algorithm)`` builds, for one configuration, pure functions of a single run:

* ``init(key, hp) -> TrainState``
* ``update_step(state, hp, update) -> (state, metrics)``: rollout (``lax.scan`` over T steps of
  N envs), intrinsic rewards, advantages (GAE or V-trace), then the update *phases* (E epochs x M
  minibatches of the clipped surrogate / policy gradient, value loss, entropy bonus, extra loss
  terms, grad-norm clipping, one optimiser per parameter group), then the intrinsic modules' own
  training steps;
* ``evaluate(state, levels, key)``: episodes on the training levels or the held-out levels.

and vmapped, jitted programs over runs (seeds x settings): ``chunk`` (K updates and an
evaluation, called from a thin Python loop between which metrics and checkpoints are written) and
``train`` (the whole run as one program). ``hp`` (:class:`~jaxrl_gen.config.HParams`) is traced,
so runs with different hyperparameters share one compile.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import optax
from flax import struct

from jaxrl_gen.algos.advantages import gae, vtrace
from jaxrl_gen.algos.plugins import OBS_TRANSFORMS, IntrinsicReward, LossContext, LossTerm, Transition
from jaxrl_gen.config import BONUSES, Config, ConfigError, HParams
from jaxrl_gen.envs.registry import get_preset, make
from jaxrl_gen.envs.spaces import Box
from jaxrl_gen.envs.wrappers import PooledVecEnv, vec_env
from jaxrl_gen.networks import ActorCritic, NetConfig

sg = jax.lax.stop_gradient


@dataclass(frozen=True)
class Algorithm:
    """What a method plugs into the core (configuration does the rest)."""

    name: str = "ppo"
    loss_terms: tuple[LossTerm, ...] = ()
    intrinsic: tuple[IntrinsicReward, ...] = ()


@dataclass(frozen=True)
class Phase:
    """One update phase: which loss, on which parameter groups, how many epochs, how often."""

    kind: str  # "joint" | "policy" | "value"
    groups: tuple[str, ...]
    epochs: int
    every: int = 1


@struct.dataclass
class RunningStats:
    """Running mean/variance (parallel Welford), kept in the training carry."""

    mean: jax.Array
    var: jax.Array
    count: jax.Array

    @classmethod
    def create(cls, shape: tuple[int, ...]) -> "RunningStats":
        return cls(jnp.zeros(shape), jnp.ones(shape), jnp.asarray(1e-4))

    def update(self, x: jax.Array) -> "RunningStats":
        b_mean, b_var, n = x.mean(0), x.var(0), x.shape[0]
        delta = b_mean - self.mean
        tot = self.count + n
        mean = self.mean + delta * n / tot
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / tot
        return RunningStats(mean, m2 / tot, tot)

    def normalize(self, x: jax.Array) -> jax.Array:
        return jnp.clip((x - self.mean) / jnp.sqrt(self.var + 1e-8), -10.0, 10.0)

    def scale(self, x: jax.Array) -> jax.Array:
        """``x`` divided by the running std, not centred (reward scaling by the return's std)."""
        return x / jnp.sqrt(self.var + 1e-8)


@struct.dataclass
class TrainState:
    params: dict
    opt_state: dict
    terms: dict
    intr: dict
    env_state: Any
    obs: jax.Array
    carry: Any
    reset: jax.Array
    episodic: dict
    obs_stats: RunningStats
    ret_stats: RunningStats
    ret_acc: jax.Array
    mix_stats: RunningStats
    mix_acc: jax.Array
    adv_var: jax.Array  # moving average of the rollouts' advantage variance, not bias-corrected (adv_std_decay)
    key: jax.Array
    update: jax.Array
    # the learner's params before each of the last actor_lag updates, [actor_lag, ...] per leaf, as a ring
    # indexed by update % actor_lag; None without actor_lag
    actor_params: Any = None


def global_norm(tree: Any) -> jax.Array:
    return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree_util.tree_leaves(tree)))


def nanmean(x: jax.Array, mask: jax.Array) -> jax.Array:
    n = mask.sum()
    return jnp.where(n > 0, jnp.where(mask, x, 0.0).sum() / jnp.maximum(n, 1), jnp.nan)


def _reduce_steps(metrics: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """Metrics over a phase's minibatch steps (leading axis): the mean, but the max for ``*_max`` keys, so that
    one minibatch's KL spike is not diluted by the rest of the update."""
    return {k: (jnp.max(v) if k.endswith("_max") else jnp.mean(v)) for k, v in metrics.items()}


def _phase_metrics(kind: str, m: dict[str, jax.Array]) -> dict[str, jax.Array]:
    """A policy phase reports no value loss and a value phase only its value loss."""
    if kind == "policy":
        return {k: v for k, v in m.items() if k != "loss/value"}
    if kind == "value":
        return {k: v for k, v in m.items() if k in ("loss/value", "grad_norm/value")}
    return m


class Trainer:
    """Builds every function of one training configuration; see the module docstring."""

    def __init__(self, cfg: Config, algorithm: Algorithm | None = None):
        from jaxrl_gen.algos.registry import build_algorithm, validate

        validate(cfg, algorithm)
        self.cfg = cfg
        self.algo = algorithm if algorithm is not None else build_algorithm(cfg)
        self.env, self.env_params = make(cfg.env, **cfg.env_options)
        if cfg.bonus != "none":
            from jaxrl_gen.algos.exploration import build_bonus

            self.algo = dataclasses.replace(
                self.algo, intrinsic=(*self.algo.intrinsic, *build_bonus(cfg, self.env, self.env_params)))
        if cfg.bonus_norm == "intrinsic" and not self.algo.intrinsic:
            raise ConfigError(f"bonus_norm='intrinsic' needs an intrinsic reward: set bonus to one of "
                              f"{', '.join(b for b in BONUSES if b != 'none')}")
        preset = get_preset(cfg.env)
        self.train_levels = preset.train_levels(
            None if cfg.num_levels < 0 else cfg.num_levels, None if cfg.start_level < 0 else cfg.start_level
        )
        self.test_levels = preset.test_levels(self.train_levels, None if cfg.test_levels == "preset" else cfg.test_levels)
        self.venv = vec_env(self.env, cfg.num_envs, self.train_levels, cfg.reset_ratio, cfg.level_pool)
        self.action_space = self.env.action_space(self.env_params)
        self.obs_space = self.env.observation_space(self.env_params)
        self.net = ActorCritic(
            NetConfig(cfg.torso, tuple(cfg.hidden), cfg.activation, cfg.cell, cfg.rnn_size, cfg.separate_value,
                      rnn_layers=cfg.rnn_layers, policy_init=cfg.policy_init, rnn_init=cfg.rnn_init),
            self.action_space,
        )
        if cfg.separate_value:
            self.phases = (
                Phase("policy", ("policy",), cfg.num_epochs),
                Phase("value", ("value",), cfg.value_epochs, cfg.value_every),
            )
        else:
            self.phases = (Phase("joint", self.net.groups, cfg.num_epochs),)
        self.transform = OBS_TRANSFORMS[cfg.obs_transform]
        self.num_updates = cfg.updates_run
        self.eval_steps = cfg.eval_steps or int(self.env_params.max_steps)
        self.chunk = jax.jit(self._chunk)
        self.train = jax.jit(self._train)
        self.init = jax.jit(self._init_runs)

    # ---------------------------------------------------------------- helpers
    @property
    def steps_per_update(self) -> int:
        return self.cfg.batch_size

    def _optimizer(self, hp: HParams) -> optax.GradientTransformation:
        if self.cfg.optimizer == "adam":
            scale = optax.scale_by_adam(eps=self.cfg.opt_eps)
        else:
            scale = optax.scale_by_rms(decay=self.cfg.rms_decay, eps=self.cfg.opt_eps, eps_in_sqrt=False)
        return optax.chain(optax.clip_by_global_norm(hp.max_grad_norm), scale)

    def _lr(self, hp: HParams, update: jax.Array) -> jax.Array:
        if self.cfg.lr_schedule == "linear":
            return hp.lr * (1.0 - update.astype(jnp.float32) / self.num_updates)
        return hp.lr

    def _prep_obs(self, stats: RunningStats, obs: jax.Array) -> jax.Array:
        return stats.normalize(obs) if self.cfg.obs_norm else obs

    def _to_env_action(self, action: jax.Array) -> jax.Array:
        if isinstance(self.action_space, Box):
            return jnp.clip(action, self.action_space.low, self.action_space.high)
        return action

    # ---------------------------------------------------------------- init
    def _init(self, key: jax.Array, hp: HParams) -> TrainState:
        k_net, k_env, k_terms, k_intr, k_run = jax.random.split(key, 5)
        obs, env_state = self.venv.reset(k_env, self.env_params)
        params = self.net.init(k_net, obs)
        opt = self._optimizer(hp)
        terms = {}
        for t, k in zip(self.algo.loss_terms, jax.random.split(k_terms, max(1, len(self.algo.loss_terms)))):
            own = t.init(k, self.net, obs)
            terms[t.name] = (own, t.optimizer(hp).init(own))
        intr, episodic = {}, {}
        n_act = self.net.num_outputs
        for m, k in zip(self.algo.intrinsic, jax.random.split(k_intr, max(1, len(self.algo.intrinsic)))):
            intr[m.name] = m.init(k, obs, n_act)
            episodic[m.name] = m.init_episodic(self.cfg.num_envs, obs, env_state)
        obs_stats = RunningStats.create(obs.shape[1:])
        if self.cfg.obs_norm:
            obs_stats = obs_stats.update(obs.astype(jnp.float32))
        return TrainState(
            params=params, opt_state={g: opt.init(p) for g, p in params.items()}, terms=terms, intr=intr,
            env_state=env_state, obs=obs, carry=self.net.initial_carry(self.cfg.num_envs),
            reset=jnp.ones(self.cfg.num_envs, bool), episodic=episodic, obs_stats=obs_stats,
            ret_stats=RunningStats.create(()), ret_acc=jnp.zeros(self.cfg.num_envs),
            mix_stats=RunningStats.create(()), mix_acc=jnp.zeros(self.cfg.num_envs),
            adv_var=jnp.zeros(()), key=k_run,
            update=jnp.zeros((), jnp.int32),
            actor_params=self._ring(params) if self.cfg.actor_lag else None,
        )

    def _ring(self, params: dict) -> dict:
        """``actor_lag`` copies of the initial params: the acting policy of the first updates."""
        return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (self.cfg.actor_lag,) + x.shape), params)

    def _acting_params(self, state: TrainState) -> tuple[dict, TrainState]:
        """The params this update's rollout acts with: the learner's own, or with ``actor_lag`` L those from
        before update ``u - L`` (the initial ones for ``u < L``), whose ring slot then takes the learner's current
        params. With ``actor_lag_spread``, a stack of L of them, ``[L, ...]`` per leaf: one per block of envs,
        the j-th from before update ``u - j``."""
        if not self.cfg.actor_lag:
            return state.params, state
        lag = self.cfg.actor_lag
        slot = state.update % lag
        # the params from before update u - age sit in slot (u - age) % L: age L alone (slot u % L, about to take the
        # learner's current params), or with the spread ages 1..L, one per block of envs
        ages = jnp.arange(1, lag + 1) if self.cfg.actor_lag_spread else lag
        acting = jax.tree_util.tree_map(lambda r: r[(state.update - ages) % lag], state.actor_params)
        ring = jax.tree_util.tree_map(lambda r, p: r.at[slot].set(p), state.actor_params, state.params)
        return acting, state.replace(actor_params=ring)

    def _init_runs(self, keys: jax.Array, hp: HParams) -> TrainState:
        """Every run's initial state, one run after another (``lax.map``), not vmapped: the vmapped
        orthogonal initialisers become batched LAPACK QR calls, whose CPU kernel (jaxlib 0.10.2,
        ``ParallelBatchMap``) can deadlock XLA's thread pool when two run at once. Init runs once, so
        the sequential loop costs nothing that matters."""
        return jax.lax.map(lambda a: self._init(*a), (keys, hp))

    # ---------------------------------------------------------------- rollout
    def _act(self, acting: dict, carry: Any, obs: jax.Array, reset: jax.Array):
        """One network step of every env with the acting params: one set, or with ``actor_lag_spread`` a stack of
        L, each applied to its block of ``num_envs / L`` consecutive envs."""
        if not self.cfg.actor_lag_spread:
            return self.net.apply(acting, carry, obs, reset)
        lag = self.cfg.actor_lag
        split = lambda x: x.reshape((lag, x.shape[0] // lag) + x.shape[1:])
        join = lambda x: x.reshape((-1,) + x.shape[2:])
        blocks = jax.vmap(self.net.apply)(acting, *jax.tree_util.tree_map(split, (carry, obs, reset)))
        return jax.tree_util.tree_map(join, blocks)

    @property
    def bootstrap_slots(self) -> int | None:
        """Truncations one env can have in a rollout, ``ceil(T / max_steps)`` (an episode that
        truncates lasts ``max_steps`` steps), or None where that bound is unknown or no saving.

        With a bound, the value of a truncated episode's final observation is computed after the
        rollout on at most ``N * slots`` observations, not by a second network pass every step
        (elsewhere ``V(s_{t+1})`` is the next step's value)."""
        try:
            max_steps = int(self.env_params.max_steps)
        except (AttributeError, TypeError, jax.errors.ConcretizationTypeError):
            return None
        slots = -(-self.cfg.num_steps // max(max_steps, 1))
        return slots if slots < self.cfg.num_steps else None

    def _rollout(self, state: TrainState, hp: HParams, acting: dict | None = None):
        """T steps of every env, acting with ``acting``: the learner's params, or with ``actor_lag`` older ones
        (stacked per block of envs with ``actor_lag_spread``). Left out, as ``update_step`` and the explore bench
        leave it, :meth:`_acting_params` picks them and turns the lag ring; the values that bootstrap truncations
        and the rollout's end are the learner's."""
        if acting is None:
            acting, state = self._acting_params(state)
        cfg, net = self.cfg, self.net
        keep_next = bool(self.algo.intrinsic)
        slots = self.bootstrap_slots
        n, rows = cfg.num_envs, jnp.arange(cfg.num_envs)

        def step(carry, t):
            s, key, buf, pool = carry
            key, k_act, k_env = jax.random.split(key, 3)
            obs_in = self._prep_obs(s.obs_stats, s.obs)
            net_carry, out = self._act(acting, s.carry, obs_in, s.reset)
            dist = net.dist(out.dist_params)
            action = dist.sample(seed=k_act)
            logp = dist.log_prob(action)
            (obs, env_state, reward, term, trunc, info), pool = self.venv.step_pool(
                k_env, s.env_state, self._to_env_action(action), self.env_params, pool
            )
            done = term | trunc
            final_obs = info["final_obs"]
            if slots is None:
                _, out_next = net.apply(s.params, net_carry, self._prep_obs(s.obs_stats, final_obs), jnp.zeros_like(done))
                extra = {"next_value": out_next.value}
            else:
                # park (t, final obs, carry) of each truncation in its env's next free slot
                col = jnp.where(trunc, buf["count"], slots)
                put = lambda b, x: b.at[rows, col].set(x, mode="drop")
                buf = {"t": put(buf["t"], t), "obs": put(buf["obs"], final_obs),
                       "carry": jax.tree_util.tree_map(put, buf["carry"], net_carry),
                       "count": buf["count"] + trunc.astype(jnp.int32)}
                extra = {}
            obs_stats = s.obs_stats.update(obs.astype(jnp.float32)) if cfg.obs_norm else s.obs_stats
            # baselines-style reward scaling: running std of the discounted return
            ret_acc = s.ret_acc * hp.gamma + reward
            ret_stats = s.ret_stats.update(ret_acc) if cfg.reward_norm else s.ret_stats
            r_train = jnp.clip(ret_stats.scale(reward), -10, 10) if cfg.reward_norm else reward
            episodic, feats = dict(s.episodic), {}
            tr = Transition(s.obs, action, final_obs, done, obs, env_state, info["final_state"])
            for m in self.algo.intrinsic:
                episodic[m.name], feats[m.name] = m.on_step(s.intr[m.name], s.episodic[m.name], tr)
            rec = dict(
                obs=obs_in, action=action, logp=logp, value=out.value,
                reward=r_train, ext_reward=reward, terminated=term, truncated=trunc, done=done,
                reset=s.reset, episode=info["episode"], intrinsic=feats, **extra,
            )
            if keep_next:
                rec["next_obs"] = final_obs
                rec["raw_obs"] = s.obs
            s = s.replace(
                env_state=env_state, obs=obs, carry=net_carry, reset=done, episodic=episodic,
                obs_stats=obs_stats, ret_stats=ret_stats, ret_acc=jnp.where(done, 0.0, ret_acc),
            )
            return (s, key, buf, pool), rec

        carry0 = state.carry
        buf = None
        if slots is not None:
            grow = lambda x: jnp.zeros((n, slots) + x.shape[1:], x.dtype)
            buf = {"t": jnp.full((n, slots), cfg.num_steps, jnp.int32), "obs": grow(state.obs),
                   "carry": jax.tree_util.tree_map(grow, state.carry), "count": jnp.zeros(n, jnp.int32)}
        key = state.key
        if isinstance(self.venv, PooledVecEnv):
            key, k_pool = jax.random.split(key)
            pool = self.venv.new_pool(k_pool, self.env_params)
        else:
            pool = None
        (state, key, buf, pool), traj = jax.lax.scan(step, (state, key, buf, pool), jnp.arange(cfg.num_steps))
        if pool is not None:  # episodes that began on a pool level already handed out in this rollout
            traj["pool_reused"] = jnp.maximum(pool.used - self.venv.pool_size, 0)
        if slots is not None:
            traj["next_value"] = self._next_values(state, traj["value"], buf)
        traj["carry0"] = carry0
        return state.replace(key=key), traj

    def _next_values(self, state: TrainState, values: jax.Array, buf: dict[str, Any]) -> jax.Array:
        """``V(s_{t+1})`` for every step ``[T, N]``: the next step's value, the value after the
        rollout for the last step, and the parked final observations' values where an episode
        truncated (where one terminated the entry is never used)."""
        net, n, slots = self.net, self.cfg.num_envs, buf["t"].shape[1]
        # one network pass over the observation after the rollout and the parked ones
        join = lambda now, parked: jnp.concatenate([now, parked.reshape((n * slots,) + parked.shape[2:])], 0)
        carry = jax.tree_util.tree_map(join, state.carry, buf["carry"])
        obs = self._prep_obs(state.obs_stats, join(state.obs, buf["obs"]))
        _, out = net.apply(state.params, carry, obs, jnp.zeros(n * (slots + 1), bool))
        nxt = jnp.concatenate([values[1:], out.value[None, :n]], 0)
        cols = jnp.broadcast_to(jnp.arange(n)[:, None], (n, slots))
        return nxt.at[buf["t"], cols].set(out.value[n:].reshape(n, slots), mode="drop")

    # ---------------------------------------------------------------- losses
    def _forward(self, params, batch, obs):
        """Network outputs on a minibatch: flat ``[B]`` (feed-forward) or ``[T, n]`` sequences."""
        if not self.net.recurrent:
            return self.net.apply(params, self.net.initial_carry(obs.shape[0]), obs, batch["reset"])[1]
        return self.net.apply(params, batch["carry0"], obs, batch["reset"], sequence=True)[1]

    def _loss(self, train_p, frozen_p, own, batch, hp, key, phase: Phase, update):
        cfg = self.cfg
        params = {**frozen_p, **train_p}
        k_tr, k_terms = jax.random.split(key)
        obs = self.transform(k_tr, batch["obs"])
        if self.fused_vtrace:
            out = self._forward_rollout(params, batch, obs)
            adv, ret = self._vtrace_targets(out, batch, hp)
            batch = {**batch, "adv": self._norm_adv(adv), "ret": ret}
        else:
            out = self._forward(params, batch, obs)
        dist = self.net.dist(out.dist_params)
        logp = dist.log_prob(batch["action"])
        entropy = dist.entropy().mean()
        ratio = jnp.exp(logp - batch["logp"])
        adv = batch["adv"]
        if cfg.policy_loss == "clip":
            pg = -jnp.minimum(ratio * adv, jnp.clip(ratio, 1 - hp.clip_eps, 1 + hp.clip_eps) * adv).mean()
        else:
            pg = -(logp * sg(adv)).mean()
        v_err = (out.value - batch["ret"]) ** 2
        if cfg.value_clip:
            v_clip = batch["value"] + jnp.clip(out.value - batch["value"], -hp.vclip_eps, hp.vclip_eps)
            v_err = jnp.maximum(v_err, (v_clip - batch["ret"]) ** 2)
        v_loss = 0.5 * v_err.mean()
        if phase.kind == "joint":
            total = pg + hp.vf_coef * v_loss - hp.ent_coef * entropy
        elif phase.kind == "policy":
            total = pg - hp.ent_coef * entropy
        else:
            total = v_loss
        if cfg.loss_sum_time:
            total = total * cfg.num_steps
        metrics = {
            "loss/policy": pg, "loss/value": v_loss, "loss/entropy": entropy,
            "loss/approx_kl": ((ratio - 1) - jnp.log(ratio)).mean(),
            "loss/clip_frac": (jnp.abs(ratio - 1) > hp.clip_eps).mean(),
        }
        fwd = lambda p: (lambda o: self._forward(p, batch, o))
        for term, k in zip(self.algo.loss_terms, jax.random.split(k_terms, max(1, len(self.algo.loss_terms)))):
            if phase.kind not in term.phases:
                continue
            ctx = LossContext(params, batch, out, dist, hp, k, fwd(params), self.net, update)
            agent_term, _, m = term.loss(ctx, sg(own[term.name]))
            sp, sout = sg(params), jax.tree_util.tree_map(sg, out)
            ctx_own = LossContext(sp, batch, sout, self.net.dist(sout.dist_params), hp, k, fwd(sp), self.net, update)
            _, own_term, _ = term.loss(ctx_own, own[term.name])
            total = total + agent_term + own_term
            metrics.update({f"{term.name}/{n}": v for n, v in m.items()})
        return total, metrics

    # ---------------------------------------------------------------- update
    def _forward_rollout(self, params, traj, obs):
        """Network outputs on a whole rollout ``[T, N]`` in rollout order."""
        if self.net.recurrent:
            return self._forward(params, traj, obs)
        t, n = traj["done"].shape
        flat = {"reset": traj["reset"].reshape(t * n)}
        out = self._forward(params, flat, obs.reshape((t * n,) + obs.shape[2:]))
        return jax.tree_util.tree_map(lambda x: x.reshape((t, n) + x.shape[1:]), out)

    def _targets(self, params, traj, hp):
        """Advantages and value targets for the whole rollout ``[T, N]``."""
        if self.cfg.advantage == "gae":
            return gae(traj["reward"], traj["value"], traj["next_value"], self._bootstrap_cut(traj, hp), traj["done"],
                       hp.gamma, hp.gae_lambda)
        return self._vtrace_targets(self._forward_rollout(params, traj, traj["obs"]), traj, hp)

    @staticmethod
    def _bootstrap_cut(traj: dict[str, Any], hp: HParams) -> jax.Array:
        """Per step, the share of ``V(s_{t+1})`` the targets drop: all of it where the episode terminated, and
        ``1 - truncation_bootstrap`` where it was truncated (0 by default: truncation is not termination)."""
        trunc = traj["truncated"].astype(jnp.float32) * (1.0 - hp.truncation_bootstrap)
        return jnp.maximum(traj["terminated"].astype(jnp.float32), trunc)

    def _vtrace_targets(self, out, traj, hp):
        """V-trace with the policy of ``out`` (outputs on the rollout) as target and the acting
        policy as behaviour."""
        logp = self.net.dist(sg(out.dist_params)).log_prob(traj["action"])
        values = sg(out.value)
        nxt = jnp.concatenate([values[1:], traj["next_value"][-1:]], 0)
        nxt = jnp.where(traj["done"], traj["next_value"], nxt)
        vs, pg_adv = vtrace(traj["reward"], values, nxt, self._bootstrap_cut(traj, hp), traj["done"],
                            logp - traj["logp"], hp.gamma, hp.gae_lambda)
        return pg_adv, vs

    def _norm_adv(self, adv: jax.Array, std: jax.Array | None = None) -> jax.Array:
        """Advantages normalised, where ``norm_adv`` is set: centred on their mean (unless ``adv_center`` is
        false, so their signs survive) and divided by ``std``, by default their own."""
        if not self.cfg.norm_adv:
            return adv
        centred = adv - adv.mean() if self.cfg.adv_center else adv
        return centred / ((adv.std() if std is None else std) + 1e-5)

    @staticmethod
    def _adv_scale(state: TrainState, adv: jax.Array, hp: HParams) -> tuple[jax.Array, jax.Array]:
        """The std that ``norm_adv`` divides this rollout's advantages by, and the new moving variance: the
        rollout's own std when ``adv_std_decay`` is 0, else the bias-corrected moving average's."""
        d = hp.adv_std_decay
        var = d * state.adv_var + (1.0 - d) * jnp.var(adv)
        avg = jnp.sqrt(var / (1.0 - d ** (state.update + 1).astype(jnp.float32)))
        return jnp.where(d > 0, avg, jnp.std(adv)), var

    @property
    def fused_vtrace(self) -> bool:
        """V-trace from the loss's own forward pass (as IMPALA's learner does) instead of a
        separate one: exact when the update is one pass over the whole rollout with one joint loss,
        no augmentation and no extra loss terms, as in the thesis's IMPALA setup."""
        c = self.cfg
        return (c.advantage == "vtrace" and c.num_epochs == 1 and c.num_minibatches == 1 and not c.separate_value
                and c.obs_transform == "none" and not self.algo.loss_terms)

    def _minibatches(self, key, batch):
        """Shuffle and split into ``num_minibatches``: over samples, or over envs if recurrent."""
        m = self.cfg.num_minibatches
        t, n = batch["done"].shape
        if self.net.recurrent:
            perm = jax.random.permutation(key, n)
            def split(x, axis):
                x = jnp.take(x, perm, axis=axis)
                x = jnp.moveaxis(x, axis, 0).reshape((m, n // m) + x.shape[:axis] + x.shape[axis + 1:])
                return jnp.moveaxis(x, 1, axis + 1)
            seq = {k: split(v, 1) for k, v in batch.items() if k != "carry0"}
            seq["carry0"] = jax.tree_util.tree_map(lambda c: split(c, 0), batch["carry0"])
            return seq
        perm = jax.random.permutation(key, t * n)
        flat = {k: v.reshape((t * n,) + v.shape[2:])[perm] for k, v in batch.items() if k != "carry0"}
        return jax.tree_util.tree_map(lambda x: x.reshape((m, -1) + x.shape[1:]), flat)

    def _run_phase(self, phase: Phase, state: TrainState, traj, hp, key, update):
        opt = self._optimizer(hp)
        lr = self._lr(hp, update)
        term_opts = {t.name: t.optimizer(hp) for t in self.algo.loss_terms}
        grad_fn = jax.grad(self._loss, argnums=(0, 2), has_aux=True)

        # GAE targets depend only on the rollout: computed and normalised once per phase, as (normalised advantages,
        # returns, the advantages' std before normalisation); V-trace uses the current policy, so once per epoch
        fixed, std, adv_var = None, None, state.adv_var
        if self.cfg.advantage == "gae":
            adv, ret = self._targets(state.params, traj, hp)
            std, adv_var = self._adv_scale(state, adv, hp)
            fixed = (sg(self._norm_adv(adv, std)), sg(ret), jnp.std(adv))

        # target_kl: a minibatch whose pre-step KL to the rollout policy exceeds it is not applied, nor any after it
        # in this phase (policy phases only: the value phase does not move the policy)
        kl_gate = phase.kind != "value"

        def epoch(carry, k):
            params, opt_state, terms, stop = carry
            k_perm, k_mb = jax.random.split(k)
            batch = {k2: traj[k2] for k2 in ("obs", "action", "logp", "value", "reset", "done", "carry0")}
            for name in ("raw_obs", "next_obs"):
                if name in traj:
                    batch[name] = traj[name]
            adv_std = None  # the scale that norm_adv divides out, where the advantages are known here
            if self.fused_vtrace:  # one minibatch in rollout order; targets come inside the loss
                batch.update({k2: traj[k2] for k2 in ("reward", "terminated", "truncated", "next_value")})
                mbs = jax.tree_util.tree_map(lambda x: x[None], batch)
            else:
                if fixed is not None:
                    adv, ret, adv_std = fixed
                else:
                    adv, ret = self._targets(params, traj, hp)
                    adv, ret, adv_std = sg(self._norm_adv(adv)), sg(ret), jnp.std(adv)
                batch.update(adv=adv, ret=ret)
                mbs = self._minibatches(k_perm, batch)

            def mb_step(carry, x):
                params, opt_state, terms, stop = carry
                mb, k3 = x
                train_p = {g: params[g] for g in phase.groups}
                frozen = {g: sg(p) for g, p in params.items() if g not in phase.groups}
                own = {n: v[0] for n, v in terms.items()}
                (g_net, g_own), metrics = grad_fn(train_p, frozen, own, mb, hp, k3, phase, update)
                params, opt_state = dict(params), dict(opt_state)
                for g in phase.groups:
                    upd, opt_state[g] = opt.update(g_net[g], opt_state[g], params[g])
                    params[g] = optax.apply_updates(params[g], jax.tree_util.tree_map(lambda u: -lr * u, upd))
                metrics[f"grad_norm/{phase.kind}"] = global_norm(g_net)
                new_terms = {}
                for t in self.algo.loss_terms:
                    p_own, s_own = terms[t.name]
                    if phase.kind in t.phases and p_own is not None:
                        upd, s_own = term_opts[t.name].update(g_own[t.name], s_own, p_own)
                        p_own = optax.apply_updates(p_own, upd)
                    new_terms[t.name] = (p_own, s_own)
                if kl_gate:
                    metrics["loss/approx_kl_max"] = metrics["loss/approx_kl"]
                    stop = stop | ((hp.target_kl > 0) & (metrics["loss/approx_kl"] > hp.target_kl))
                    metrics["loss/kl_stopped"] = stop.astype(jnp.float32)
                    new = (params, opt_state, new_terms)
                    params, opt_state, new_terms = jax.tree_util.tree_map(
                        lambda n, o: jnp.where(stop, o, n), new, carry[:3])
                return (params, opt_state, new_terms, stop), metrics

            keys = jax.random.split(k_mb, self.cfg.num_minibatches)
            carry, metrics = jax.lax.scan(mb_step, (params, opt_state, terms, stop), (mbs, keys))
            metrics = _reduce_steps(metrics)
            if adv_std is not None and kl_gate:
                metrics["loss/adv_std"] = adv_std
                if std is not None:
                    metrics["loss/adv_scale"] = std
            return carry, metrics

        (params, opt_state, terms, _), metrics = jax.lax.scan(
            epoch, (state.params, state.opt_state, state.terms, jnp.zeros((), bool)), jax.random.split(key, phase.epochs)
        )
        adv_var = adv_var if kl_gate else state.adv_var  # one average step per update, in its policy phase
        return state.replace(params=params, opt_state=opt_state, terms=terms, adv_var=adv_var), _reduce_steps(metrics)

    @staticmethod
    def _return_normalize(state: TrainState, reward: jax.Array, done: jax.Array | None, gamma: jax.Array):
        """``reward [T, N]`` divided by the running std of its discounted return, accumulated across
        rollouts in ``mix_acc``: reset at episode ends when ``done`` is given, never reset (RND's
        non-episodic intrinsic return) when it is ``None``."""

        def step(acc, x):
            r, d = x
            acc = acc * gamma + r
            return jnp.where(d, 0.0, acc), acc

        done = jnp.zeros(reward.shape, bool) if done is None else done
        acc, returns = jax.lax.scan(step, state.mix_acc, (reward, done))
        stats = state.mix_stats.update(returns.reshape(-1))
        return stats.scale(reward), state.replace(mix_stats=stats, mix_acc=acc)

    def _bonus_pick(self, hp: HParams) -> tuple[list[jax.Array], jax.Array]:
        """Per-module weights of the intrinsic rewards a run learns from, and their scale (times
        ``int_coef``): one module has weight 1 and scale ``coefs.int_coef_NAME`` (default 1); of several
        (``bonus = "ride+icm"``) only module ``coefs.bonus_pick`` (default 0) counts, at its own
        ``int_coef_NAME``. The others still compute their rewards and train their models on the run's data,
        which the policy never sees; so one program holds several methods, each run's choice traced (a sweep
        over ``coefs.bonus_pick``)."""
        mods = self.algo.intrinsic
        pick = hp.coefs.get("bonus_pick", jnp.float32(0.0))
        picked = [jnp.float32(1.0)] if len(mods) == 1 else [(pick == i).astype(jnp.float32) for i in range(len(mods))]
        scale = sum(w * hp.coefs.get(f"int_coef_{m.name}", jnp.float32(1.0)) for m, w in zip(mods, picked))
        return picked, jnp.asarray(scale, jnp.float32)

    def update_step(self, state: TrainState, hp: HParams, update: jax.Array):
        """One update of one run. ``update`` is the (unbatched) update index."""
        state, traj = self._rollout(state, hp)
        key, k_phase, k_intr = jax.random.split(state.key, 3)
        state = state.replace(key=key)
        metrics: dict[str, jax.Array] = {}
        int_reward = {}
        r_int_sum = jnp.zeros_like(traj["reward"])
        picked, int_scale = self._bonus_pick(hp)
        for m, w in zip(self.algo.intrinsic, picked):
            r_int = int_reward[m.name] = m.reward(state.intr[m.name], traj)
            r_int_sum = r_int_sum + w * r_int
            metrics[f"{m.name}/reward"] = r_int.mean()
        norm = self.cfg.bonus_norm
        if norm == "intrinsic":
            r_int_sum, state = self._return_normalize(state, r_int_sum, None, hp.gamma)
        reward = hp.ext_coef * traj["reward"]
        if self.algo.intrinsic:
            reward = reward + hp.int_coef * int_scale * r_int_sum
        if norm == "total":
            reward, state = self._return_normalize(state, reward, traj["done"], hp.gamma)
            reward = jnp.clip(reward, -10.0, 10.0)
        if norm != "none":
            metrics["bonus_norm/return_std"] = jnp.sqrt(state.mix_stats.var)
        if self.cfg.reward_clip > 0:
            reward = jnp.clip(reward, -self.cfg.reward_clip, self.cfg.reward_clip)
        traj = {**traj, "reward": reward, "int_reward": int_reward}
        for phase, k in zip(self.phases, jax.random.split(k_phase, len(self.phases))):
            run = lambda s, k=k, phase=phase: self._run_phase(phase, s, traj, hp, k, update)
            if phase.every > 1:
                zero = jax.eval_shape(lambda s: run(s)[1], state)
                skip = lambda s: (s, jax.tree_util.tree_map(lambda z: jnp.full(z.shape, jnp.nan, z.dtype), zero))
                state, m = jax.lax.cond(update % phase.every == 0, run, skip, state)
            else:
                state, m = run(state)
            metrics.update(_phase_metrics(phase.kind, m))
        intr = dict(state.intr)
        for m, k in zip(self.algo.intrinsic, jax.random.split(k_intr, max(1, len(self.algo.intrinsic)))):
            intr[m.name], mm = m.update(state.intr[m.name], traj, hp, k)
            metrics.update({f"{m.name}/{n}": v for n, v in mm.items()})
        ep = traj["episode"]
        metrics.update({
            "train/episode_return": nanmean(ep["return"], ep["done"]),
            "train/episode_length": nanmean(ep["length"].astype(jnp.float32), ep["done"]),
            "train/success": nanmean(ep["success"].astype(jnp.float32), ep["done"]),
            "train/episodes": ep["done"].sum().astype(jnp.float32),
            "train/reward": traj["ext_reward"].mean(),
        })
        if "pool_reused" in traj:
            metrics["train/pool_reused"] = traj["pool_reused"].astype(jnp.float32)
        return state.replace(intr=intr, update=state.update + 1), metrics

    # ---------------------------------------------------------------- evaluation
    def evaluate(self, state: TrainState, levels: jax.Array, key: jax.Array) -> dict[str, jax.Array]:
        """Stochastic policy, one episode on each of ``levels`` (``[E]`` level seeds), at most
        ``eval_steps`` steps; returns the mean return, length and success of finished episodes."""
        env, n = self.env, levels.shape[0]
        obs, env_state = jax.vmap(env.reset_to_level, in_axes=(0, None))(levels, self.env_params)
        step_env = jax.vmap(env.step, in_axes=(0, 0, 0, None))

        def step(c, k):
            obs, env_state, carry, ret, length, succ, finished = c
            k_act, k_env = jax.random.split(k)
            carry, out = self.net.apply(state.params, carry, self._prep_obs(state.obs_stats, obs), jnp.zeros(n, bool))
            action = self.net.dist(out.dist_params).sample(seed=k_act)
            obs, env_state, reward, term, trunc, info = step_env(
                jax.random.split(k_env, n), env_state, self._to_env_action(action), self.env_params)
            live = ~finished
            ret = ret + jnp.where(live, reward, 0.0)
            length = length + live
            succ = jnp.where(live & (term | trunc), info["success"].astype(jnp.float32), succ)
            return (obs, env_state, carry, ret, length, succ, finished | term | trunc), None

        z = jnp.zeros(n)
        init = (obs, env_state, self.net.initial_carry(n), z, z, z, jnp.zeros(n, bool))
        (_, _, _, ret, length, succ, fin), _ = jax.lax.scan(step, init, jax.random.split(key, self.eval_steps))
        return {"return": nanmean(ret, fin), "length": nanmean(length, fin), "success": nanmean(succ, fin),
                "episodes": fin.sum().astype(jnp.float32)}

    def _evaluate_all(self, state: TrainState) -> dict[str, jax.Array]:
        """Evaluation on the training levels and on the held-out levels (one compiled pass)."""
        k_train, k_test, k_run = jax.random.split(jax.random.fold_in(state.key, 7), 3)
        n = self.cfg.num_eval_envs
        levels = jnp.stack([self.train_levels.sample(k_train, (n,)), self.test_levels.sample(k_test, (n,))])
        res = jax.vmap(self.evaluate, in_axes=(None, 0, 0))(state, levels, jax.random.split(k_run, 2))
        return {f"eval_{name}/{m}": v[i] for i, name in enumerate(("train", "test")) for m, v in res.items()}

    # ---------------------------------------------------------------- programs over runs
    def _chunk(self, state: TrainState, hp: HParams, start: jax.Array):
        """``log_every`` updates of every run, then an evaluation of every run."""
        step = jax.vmap(self.update_step, in_axes=(0, 0, None))

        def body(s, i):
            return step(s, hp, start + i)

        state, metrics = jax.lax.scan(body, state, jnp.arange(self.cfg.log_every))
        return state, metrics, jax.vmap(self._evaluate_all)(state)

    def _train(self, keys: jax.Array, hp: HParams):
        """The whole run as one program: init, then every chunk. Metrics are ``[chunks, K, runs]``."""
        state = self._init_runs(keys, hp)

        def body(s, c):
            s, m, ev = self._chunk(s, hp, c * self.cfg.log_every)
            return s, (m, ev)

        state, (metrics, evals) = jax.lax.scan(body, state, jnp.arange(self.cfg.num_chunks))
        return state, metrics, evals


def run_keys(cfg: Config, num_runs: int | None = None) -> jax.Array:
    """One PRNG key per run: run i uses seed ``cfg.seed + i``."""
    n = cfg.num_seeds if num_runs is None else num_runs
    return jax.vmap(jax.random.PRNGKey)(jnp.arange(cfg.seed, cfg.seed + n))


def batch_hparams(cfg: Config, num_runs: int | None = None) -> HParams:
    """The config's hyperparameters repeated for ``num_runs`` runs (leading axis)."""
    n = cfg.num_seeds if num_runs is None else num_runs
    hp = HParams.from_config(cfg)
    return jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), hp)
