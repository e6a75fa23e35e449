"""Algorithm registry and up-front validation of a configuration (before anything compiles).

An algorithm is a name, a set of configuration defaults (applied under the user's options) and a
builder returning the :class:`~jaxrl_gen.algos.core.Algorithm` plug-ins (loss terms, intrinsic
rewards). Later methods (DrAC, IDAAC, RIDE, ...) register here with :func:`register`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from jaxrl_gen.config import BONUS_COEFS, BONUSES, CORE_COEFS, FIELDS, Config, ConfigError, bonus_parts


@dataclass(frozen=True)
class AlgoSpec:
    name: str
    description: str
    defaults: dict[str, Any] = field(default_factory=dict)
    build: Callable[[Config], Any] | None = None


ALGOS: dict[str, AlgoSpec] = {}


def register(spec: AlgoSpec) -> None:
    ALGOS[spec.name] = spec


register(AlgoSpec("ppo", "PPO: clipped surrogate, GAE, value clipping, entropy bonus (discrete or continuous)"))
register(AlgoSpec(
    "ppo-lstm", "PPO with an LSTM core whose carry resets at episode starts (minibatches over envs)",
    {"cell": "lstm"},
))
register(AlgoSpec(
    "impala", "IMPALA-style actor-critic: V-trace targets (rho-bar = c-bar = 1), policy gradient, RMSProp, "
    "one pass per rollout, losses summed over the rollout's steps (mean over envs)",
    # loss_sum_time: the RIDE code (and TorchBeast's IMPALA) sums each loss over time; a mean over T leaves most gradients
    # far below RMSProp's eps (1e-5, outside the square root) and the steps ~40x too small
    {"advantage": "vtrace", "policy_loss": "pg", "num_epochs": 1, "num_minibatches": 1, "optimizer": "rmsprop",
     "value_clip": False, "norm_adv": False, "gae_lambda": 1.0, "lr": 1e-3, "max_grad_norm": 40.0,
     "ent_coef": 0.01, "loss_sum_time": True},
))


def get(name: str) -> AlgoSpec:
    if name not in ALGOS:
        from jaxrl_gen.envs.registry import unknown

        raise ConfigError(str(unknown("algorithm", name, list(ALGOS))))
    return ALGOS[name]


def build_algorithm(cfg: Config):
    from jaxrl_gen.algos.core import Algorithm

    spec = get(cfg.algo)
    return spec.build(cfg) if spec.build else Algorithm(name=spec.name)


def validate(cfg: Config, algorithm: Any = None) -> None:
    """Raise :class:`ConfigError` naming the valid choices for every bad setting. ``algorithm`` (default: the
    registered one of ``cfg.algo``) adds the coefficient names its plug-ins declare to those ``coefs`` may set."""
    from jaxrl_gen.algos.plugins import OBS_TRANSFORMS
    from jaxrl_gen.envs.registry import UnknownNameError, get_preset

    get(cfg.algo)
    try:
        get_preset(cfg.env)
    except UnknownNameError as e:
        raise ConfigError(str(e)) from None
    for name, f in FIELDS.items():
        choices = f.metadata.get("choices")
        if choices and name != "bonus" and getattr(cfg, name) not in choices:
            raise ConfigError(f"option {name!r}: {getattr(cfg, name)!r} is not one of {', '.join(choices)}")
    _validate_bonus(cfg)
    _validate_coefs(cfg, build_algorithm(cfg) if algorithm is None else algorithm)
    if cfg.obs_transform not in OBS_TRANSFORMS:
        from jaxrl_gen.envs.registry import unknown

        raise ConfigError(str(unknown("obs_transform", cfg.obs_transform, list(OBS_TRANSFORMS))))
    for name in ("num_seeds", "num_envs", "num_steps", "total_steps", "num_epochs", "num_minibatches",
                 "num_eval_envs", "log_every", "checkpoint_every", "rnn_size", "rnn_layers", "reset_ratio",
                 "value_epochs", "value_every"):
        if getattr(cfg, name) < 1:
            raise ConfigError(f"option {name!r} must be >= 1, got {getattr(cfg, name)}")
    if cfg.actor_lag < 0:
        raise ConfigError(f"option 'actor_lag' must be >= 0 (0 = act with the learner's params), got {cfg.actor_lag}")
    if cfg.actor_lag_spread and (cfg.actor_lag < 1 or cfg.num_envs % cfg.actor_lag):
        raise ConfigError(f"option 'actor_lag_spread' needs actor_lag >= 1 dividing num_envs (the envs split into "
                          f"actor_lag blocks), got actor_lag {cfg.actor_lag} and num_envs {cfg.num_envs}")
    if cfg.target_kl < 0:
        raise ConfigError(f"option 'target_kl' must be >= 0 (0 = off), got {cfg.target_kl}")
    if cfg.level_pool < 0:
        raise ConfigError(f"option 'level_pool' must be >= 0 (0 = off), got {cfg.level_pool}")
    if cfg.level_pool > 0 and cfg.reset_ratio > 1:
        raise ConfigError(f"set one of reset_ratio > 1 (optimistic reset) or level_pool > 0 (levels generated "
                          f"per rollout), not both: got reset_ratio={cfg.reset_ratio}, level_pool={cfg.level_pool}")
    if cfg.bonus_norm == "total" and cfg.reward_norm:
        raise ConfigError("bonus_norm='total' normalises the summed reward, extrinsic part included; "
                          "set reward_norm=false with it (or use bonus_norm='intrinsic')")
    if not 0.0 <= cfg.truncation_bootstrap <= 1.0:
        raise ConfigError(f"option 'truncation_bootstrap' must be in [0, 1] (1 = bootstrap every truncation, 0 = "
                          f"treat it as termination), got {cfg.truncation_bootstrap}")
    if not 0.0 <= cfg.adv_std_decay < 1.0:
        raise ConfigError(f"option 'adv_std_decay' must be in [0, 1) (0 = the rollout's std), got {cfg.adv_std_decay}")
    if cfg.adv_std_decay > 0 and (not cfg.norm_adv or cfg.advantage != "gae"):
        raise ConfigError("adv_std_decay > 0 averages the std that norm_adv divides GAE advantages by; set "
                          f"norm_adv=true and advantage='gae' with it (got norm_adv={cfg.norm_adv}, "
                          f"advantage={cfg.advantage!r})")
    if not cfg.adv_center and not cfg.norm_adv:
        raise ConfigError("adv_center=false chooses how norm_adv normalises; set norm_adv=true with it")
    if cfg.policy_init <= 0:
        raise ConfigError(f"option 'policy_init' must be > 0 (the policy head's initial gain), got {cfg.policy_init}")
    if cfg.rnn_init != "flax" and cfg.cell != "lstm":
        raise ConfigError(f"option 'rnn_init'={cfg.rnn_init!r} sets the LSTM's initialisers; cell={cfg.cell!r} has "
                          "none to set (use cell='lstm', or rnn_init='flax')")
    if cfg.eval_steps < 0:
        raise ConfigError(f"option 'eval_steps' must be >= 0, got {cfg.eval_steps}")
    if any(h < 1 for h in cfg.hidden):
        raise ConfigError(f"option 'hidden' must hold positive sizes, got {cfg.hidden}")
    if cfg.cell != "none":
        if cfg.num_envs % cfg.num_minibatches:
            raise ConfigError(
                f"recurrent minibatches split the envs: num_envs={cfg.num_envs} is not divisible by "
                f"num_minibatches={cfg.num_minibatches}")
    elif cfg.batch_size % cfg.num_minibatches:
        raise ConfigError(
            f"num_envs * num_steps = {cfg.batch_size} is not divisible by num_minibatches={cfg.num_minibatches}")
    if cfg.total_steps < cfg.batch_size:
        raise ConfigError(
            f"total_steps={cfg.total_steps} is less than one update (num_envs * num_steps = {cfg.batch_size})")
    for k, v in cfg.env_options.items():
        if not isinstance(k, str):
            raise ConfigError(f"env_options keys must be names, got {k!r}")
    try:
        from jaxrl_gen.envs.registry import make

        make(cfg.env, **cfg.env_options)
    except UnknownNameError as e:
        raise ConfigError(str(e)) from None
    except (TypeError, ValueError) as e:
        raise ConfigError(f"environment {cfg.env!r}: {e}") from None


def _validate_bonus(cfg: Config) -> None:
    """``bonus``: one of BONUSES, or distinct bonuses other than none joined by '+'; ``coefs.bonus_pick``
    (which of them each run learns from) an index into them. ``coefs.int_coef_NAME`` is checked with the other
    coefficient names, in :func:`_validate_coefs`."""
    parts = bonus_parts(cfg.bonus)
    if any(b not in BONUSES[1:] for b in parts) or len(set(parts)) < len(parts):
        raise ConfigError(f"option 'bonus': {cfg.bonus!r} is not one of {', '.join(BONUSES)}, nor distinct ones "
                          f"of {', '.join(BONUSES[1:])} joined by '+' (e.g. ride+icm)")
    named = ", ".join(f"{i} = {b}" for i, b in enumerate(parts)) or "none: bonus is 'none'"
    pick = cfg.coefs.get("bonus_pick")
    if pick is not None and (float(pick) != int(pick) or not 0 <= int(pick) < len(parts)):
        raise ConfigError(f"coefs.bonus_pick={pick!r} picks no bonus of bonus={cfg.bonus!r}; valid: {named}")


def _validate_coefs(cfg: Config, algorithm: Any) -> None:
    """Every name in ``coefs`` is one the library reads (:data:`CORE_COEFS`, :data:`BONUS_COEFS`: known whatever the
    bonus, so a preset's coefficients also serve ``--bonus none``), one the algorithm's plug-ins declare, or
    ``int_coef_NAME`` of one of its intrinsic modules (the scale ``Trainer._bonus_pick`` reads); a typo would
    otherwise set nothing and leave the default in force, silently."""
    plugins = (*algorithm.loss_terms, *algorithm.intrinsic)
    own_scales = [f"int_coef_{m.name}" for m in algorithm.intrinsic if f"int_coef_{m.name}" not in CORE_COEFS]
    valid = [*CORE_COEFS, *BONUS_COEFS, *own_scales, *(n for p in plugins for n in p.coefs)]
    for k in cfg.coefs:
        if k not in valid:
            from jaxrl_gen.envs.registry import unknown

            raise ConfigError(f"coefs.{k}: {unknown('traced coefficient', k, valid)} (a custom loss term or intrinsic "
                              "reward declares the names it reads in its `coefs` attribute)")


def config_for(algo: str, options: dict[str, Any] | None = None) -> Config:
    """The defaults, then the algorithm's defaults, then ``options``."""
    from jaxrl_gen.config import build

    spec = get(algo)
    cfg = build({**spec.defaults, "algo": algo})
    return build(options or {}, cfg)
