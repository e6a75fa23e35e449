"""Run configuration: one flat dataclass, so that the CLI, TOML/YAML config files and sweeps all
name options the same way.

Fields marked ``traced`` become :class:`HParams`, a pytree passed *into* the compiled program,
so a sweep can vmap over them without recompiling. All other fields are static: they fix shapes
or program structure (sizes, network, algorithm variant) and a change means a new compile.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax.numpy as jnp
from flax import struct


#: exploration bonuses (:mod:`jaxrl_gen.algos.exploration`); "none" = no intrinsic reward
BONUSES = ("none", "ride", "count", "rnd", "icm", "only_episodic_counts", "no_episodic_counts")
#: initialisers of the LSTM core (``rnn_init``): flax's defaults, or PyTorch's ``nn.LSTM`` (the original codes')
RNN_INITS = ("flax", "torch")
#: the traced coefficients the core reads: which bonus of several each run learns from, and each bonus's scale
CORE_COEFS = ("bonus_pick", *(f"int_coef_{b}" for b in BONUSES[1:]))
#: the traced coefficients the bonus modules read (``--coefs NAME=V``): name -> (default, what it sets). With
#: ``bonus_pick`` and ``int_coef_NAME`` (:data:`CORE_COEFS`) these are the names the library knows; a custom
#: loss term or intrinsic reward declares its own in its ``coefs`` attribute, and any other name is refused.
BONUS_COEFS: dict[str, tuple[float, str]] = {
    "fwd_coef": (10.0, "weight of the forward model's loss (ride, icm, no_episodic_counts)"),
    "inv_coef": (0.1, "weight of the inverse model's loss (ride, icm, no_episodic_counts)"),
    "rnd_coef": (0.1, "weight of RND's predictor loss"),
    "int_lr": (1e-4, "learning rate of the bonus models' optimiser"),
    "int_max_grad_norm": (40.0, "gradient clip of the bonus models' optimiser"),
    "fwd_target_grad": (1.0, "share of the forward loss's gradient reaching the embedding through phi(s')"),
}


def bonus_parts(bonus: str) -> tuple[str, ...]:
    """The bonuses of a ``bonus`` option: ``"ride+icm"`` -> ``("ride", "icm")`` (several run in one program,
    the traced ``coefs.bonus_pick`` choosing whose reward each run learns from); ``"none"`` -> ``()``."""
    return () if bonus == "none" else tuple(bonus.split("+"))


def picked_bonus(bonus: str, coefs: dict[str, Any], params: dict[str, Any] | None = None) -> str | None:
    """The bonus a run learns from: of ``bonus_parts(bonus)``, the one at its sweep setting's
    ``coefs.bonus_pick`` (``params``), else at ``coefs["bonus_pick"]``, else the first; None without a bonus."""
    parts = bonus_parts(bonus)
    pick = (params or {}).get("coefs.bonus_pick", coefs.get("bonus_pick", 0))
    return parts[int(pick)] if parts else None


class ConfigError(ValueError):
    """Bad user input; the CLI prints it and exits with code 2 before anything compiles."""


def _f(default: Any, help: str, traced: bool = False, choices: tuple[str, ...] | None = None, **kw: Any):
    meta = {"help": help, "traced": traced, "choices": choices}
    if isinstance(default, (dict, list)):
        return field(default_factory=lambda d=default: type(d)(d), metadata=meta)
    return field(default=default, metadata=meta, **kw)


@dataclass
class Config:
    # what to run
    algo: str = _f("ppo", "algorithm (see --help for the list)")
    env: str = _f("gridnav", "environment preset name or alias")
    env_options: dict = _f({}, "overrides of the env preset's static/param fields, e.g. {size = 6}")
    seed: int = _f(0, "base seed; seed i of --num-seeds K uses seed + i")
    num_seeds: int = _f(1, "independent runs vmapped in one program")
    # sizes (static)
    num_envs: int = _f(32, "parallel training environments per run")
    num_steps: int = _f(32, "rollout length T per update")
    total_steps: int = _f(500_000, "environment steps per run (trained as whole chunks of log_every updates of num_envs x num_steps)")
    num_epochs: int = _f(4, "epochs over each rollout (policy phase for separate nets)")
    num_minibatches: int = _f(4, "minibatches per epoch")
    # levels (Procgen protocol)
    num_levels: int = _f(-1, "training levels (0 = full distribution, -1 = the preset's default)")
    start_level: int = _f(-1, "first training level (-1 = the preset's default)")
    test_levels: str = _f("preset", "held-out levels", choices=("preset", "full", "disjoint"))
    reset_ratio: int = _f(1, "1 = reset every finished env in the same step; r > 1 = optimistic reset "
                          "generating ceil(num_envs / r) new levels per step")
    level_pool: int = _f(0, "0 = off; k > 0 = generate k * num_envs levels in one batch before each rollout "
                         "and hand them in turn to the envs that finish (instead of reset_ratio; for slow "
                         "generators)")
    # network (static)
    torso: str = _f("mlp", "network torso", choices=("mlp", "minigrid", "impala"))
    hidden: list = _f([64, 64], "hidden layer sizes of the torso's dense part")
    activation: str = _f("tanh", "MLP activation", choices=("tanh", "relu", "elu"))
    cell: str = _f("none", "recurrent core; its carry resets at episode starts", choices=("none", "lstm", "gru"))
    rnn_size: int = _f(128, "recurrent core width")
    rnn_layers: int = _f(1, "stacked recurrent layers")
    policy_init: float = _f(0.01, "gain of the policy head's orthogonal initialiser: 0.01 starts near uniform (the PPO "
                            "codes'), 1 as the RIDE code's policy layer (its LSTM's output, orthogonal gain 1)")
    rnn_init: str = _f("flax", "LSTM initialisers: flax's cell (LeCun normal input kernels, orthogonal recurrent kernels, "
                       "zero biases) or PyTorch's nn.LSTM, as the RIDE code's (every weight U(-1/sqrt(H), 1/sqrt(H)) "
                       "for width H, each gate's bias the sum of two such draws, b_ih + b_hh)", choices=RNN_INITS)
    separate_value: bool = _f(False, "separate policy and value networks with their own optimisers")
    value_epochs: int = _f(1, "value-phase epochs (separate_value only)")
    value_every: int = _f(1, "run the value phase every N updates (separate_value only)")
    # estimator / loss structure (static)
    advantage: str = _f("gae", "advantage estimator (V-trace is recomputed each epoch with the current policy)",
                        choices=("gae", "vtrace"))
    policy_loss: str = _f("clip", "clipped surrogate (PPO) or plain policy gradient (A2C/IMPALA)",
                          choices=("clip", "pg"))
    value_clip: bool = _f(True, "clip the value loss around the rollout values")
    actor_lag: int = _f(0, "updates the acting policy trails the learner: rollout u acts with the params from before "
                        "update u - actor_lag (0 = on-policy, the learner's own). Stands in for the queue of an "
                        "asynchronous learner such as TorchBeast's (40 actors, 4 learner threads in the RIDE code). The "
                        "values that bootstrap truncations and the rollout's end are the learner's; V-trace recomputes "
                        "the others with the learner's params, GAE keeps the acting policy's; V-trace's or PPO's "
                        "ratio corrects for the lag")
    actor_lag_spread: bool = _f(False, "with actor_lag L, spread the lag over the envs instead: the envs split into L "
                                "equal blocks and block j (1..L) acts with the params from before update u - j, so "
                                "one rollout mixes policies of L ages (mean lag (L + 1) / 2), as an asynchronous "
                                "learner's batch mixes unrolls of different staleness; num_envs must divide by L")
    loss_sum_time: bool = _f(False, "scale the policy, value and entropy losses by the rollout length T: a sum over "
                             "time of the mean over envs, as the RIDE code computes them (TorchBeast sums over the "
                             "envs too), not a mean over both; the gradient is T times larger, which matters against "
                             "RMSProp's eps and the gradient clip (on by default for --algo impala)")
    norm_adv: bool = _f(True, "normalise advantages over the rollout")
    adv_center: bool = _f(True, "with norm_adv, subtract the rollout's mean advantage before dividing by its std "
                          "(false: divide only, so each advantage keeps its sign)")
    obs_norm: bool = _f(False, "normalise observations with running statistics")
    reward_norm: bool = _f(False, "divide rewards by the running std of the discounted return")
    bonus_norm: str = _f("none", "before each update, divide the intrinsic reward by the running std of its "
                         "non-episodic discounted return (intrinsic, as RND), or the summed reward by that of its "
                         "discounted return (total: then only the ratio ext_coef / int_coef matters); none = raw",
                         choices=("none", "intrinsic", "total"))
    reward_clip: float = _f(0.0, "clip the summed (extrinsic + intrinsic) reward to [-c, c]; 0 = off")
    obs_transform: str = _f("none", "observation transform applied inside the loss (data augmentation)")
    optimizer: str = _f("adam", "optimiser", choices=("adam", "rmsprop"))
    opt_eps: float = _f(1e-5, "optimiser epsilon")
    rms_decay: float = _f(0.99, "RMSProp decay (alpha)")
    lr_schedule: str = _f("constant", "learning-rate schedule", choices=("constant", "linear"))
    # traced hyperparameters (vmappable)
    lr: float = _f(2.5e-3, "learning rate", traced=True)
    gamma: float = _f(0.99, "discount", traced=True)
    gae_lambda: float = _f(0.95, "GAE lambda (V-trace lambda when advantage=vtrace)", traced=True)
    truncation_bootstrap: float = _f(1.0, "share of the value bootstrapped at a time-limit truncation: 1 = all (a "
                                          "truncation is not a termination), 0 = none, as the RIDE and TorchBeast code, "
                                          "whose envs report the time limit as the episode's end", traced=True)
    clip_eps: float = _f(0.2, "PPO ratio clip", traced=True)
    vclip_eps: float = _f(0.2, "value clip", traced=True)
    vf_coef: float = _f(0.5, "value loss coefficient", traced=True)
    ent_coef: float = _f(0.01, "entropy bonus coefficient", traced=True)
    max_grad_norm: float = _f(0.5, "global gradient-norm clip", traced=True)
    target_kl: float = _f(0.0, "skip the rest of an update's policy minibatches once one's approx KL to the rollout "
                                "policy exceeds this (0 = off)", traced=True)
    adv_std_decay: float = _f(0.0, "with norm_adv, 0 = divide the advantages by the rollout's std; d in (0, 1) = by the "
                                   "std of a bias-corrected moving average of the rollouts' advantage variance, decay d "
                                   "per update, so one rollout's spread does not set its own step size (GAE only)",
                              traced=True)
    ext_coef: float = _f(1.0, "extrinsic reward coefficient (0 = exploration only)", traced=True)
    int_coef: float = _f(0.0, "intrinsic reward coefficient", traced=True)
    coefs: dict = _f({}, "algorithm-specific traced coefficients, e.g. {fwd_coef = 1.0} or fwd_coef=1.0; an "
                         "unknown name is refused, naming the valid ones")
    # exploration (static; see jaxrl_gen.algos.exploration)
    bonus: str = _f("none", "exploration bonus (intrinsic reward, scaled by int_coef); several joined by '+' "
                    "(e.g. ride+icm) share one program, coefs.bonus_pick (0, 1, ...) choosing each run's "
                    "and coefs.int_coef_NAME scaling it", choices=BONUSES)
    count_table_bits: int = _f(22, "log2 buckets of the training-lifetime state-count table (bonus=count)")
    # evaluation and logging (static)
    num_eval_envs: int = _f(64, "environments per evaluation (train levels and held-out levels)")
    eval_steps: int = _f(0, "steps per evaluation (0 = the env's max_steps); first episode per env counts")
    log_every: int = _f(20, "updates per compiled chunk: metrics, evaluation and progress between chunks")
    checkpoint_every: int = _f(1, "chunks between checkpoints")
    out: str = _f("", "run directory (default: runs/<env>-<algo>-<time>)")
    devices: int = _f(0, "devices to use (0 = all visible); see jaxrl_gen.sharding")
    parallel: str = _f("auto", "multi-device layout: split the runs, or the env batch of each run (data parallel)",
                       choices=("auto", "runs", "envs"))

    # ------------------------------------------------------------------------------------
    @property
    def batch_size(self) -> int:
        return self.num_envs * self.num_steps

    @property
    def num_updates(self) -> int:
        return max(1, self.total_steps // self.batch_size)

    @property
    def num_chunks(self) -> int:
        return math.ceil(self.num_updates / self.log_every)

    @property
    def updates_run(self) -> int:
        """The updates a run trains: ``num_updates`` rounded up to whole chunks of ``log_every``, as every
        chunk is one compiled program of that many updates (the linear lr schedule decays over these)."""
        return self.num_chunks * self.log_every

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **kw: Any) -> "Config":
        return dataclasses.replace(self, **kw)


FIELDS = {f.name: f for f in dataclasses.fields(Config)}
TRACED = tuple(n for n, f in FIELDS.items() if f.metadata["traced"])


def flags(names: Sequence[str]) -> str:
    """Option names as the command line spells them, comma-joined (``["int_coef"]`` -> ``"--int-coef"``), for errors."""
    return ", ".join("--" + n.replace("_", "-") for n in names)


@struct.dataclass
class HParams:
    """Traced hyperparameters of one run (leading axis = runs when vmapped)."""

    lr: jnp.ndarray
    gamma: jnp.ndarray
    gae_lambda: jnp.ndarray
    truncation_bootstrap: jnp.ndarray
    clip_eps: jnp.ndarray
    vclip_eps: jnp.ndarray
    vf_coef: jnp.ndarray
    ent_coef: jnp.ndarray
    max_grad_norm: jnp.ndarray
    target_kl: jnp.ndarray
    adv_std_decay: jnp.ndarray
    ext_coef: jnp.ndarray
    int_coef: jnp.ndarray
    coefs: dict

    @classmethod
    def from_config(cls, cfg: Config) -> "HParams":
        vals = {n: jnp.asarray(getattr(cfg, n), jnp.float32) for n in TRACED if n != "coefs"}
        return cls(coefs={k: jnp.asarray(v, jnp.float32) for k, v in cfg.coefs.items()}, **vals)


def coerce(name: str, value: Any) -> Any:
    """Convert ``value`` (e.g. a command-line string) to the type of field ``name``."""
    if name not in FIELDS:
        from jaxrl_gen.envs.registry import unknown

        raise ConfigError(str(unknown("option", name, list(FIELDS))))
    default = Config().__getattribute__(name)
    if isinstance(value, str) and not isinstance(default, str):
        try:
            if isinstance(default, bool):
                low = value.lower()
                if low not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError(value)
                return low in ("true", "1", "yes")
            if isinstance(default, (dict, list)):
                return _read_collection(value)
            return type(default)(float(value)) if isinstance(default, int) else type(default)(value)
        except (ValueError, json.JSONDecodeError) as e:
            raise ConfigError(f"option {name!r}: cannot read {value!r} as {type(default).__name__}") from e
    if isinstance(default, bool) and not isinstance(value, bool):
        raise ConfigError(f"option {name!r} must be true or false, got {value!r}")
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"option {name!r} must be a number, got {value!r}")
        if isinstance(default, int) and float(value) != int(value):
            raise ConfigError(f"option {name!r} must be an integer, got {value!r}")
        return type(default)(value)
    if isinstance(default, (dict, list)) and not isinstance(value, type(default)):
        raise ConfigError(f"option {name!r} must be a {type(default).__name__}, got {value!r}")
    if isinstance(default, str) and not isinstance(value, str):
        raise ConfigError(f"option {name!r} must be a string, got {value!r}")
    return value


def _read_collection(text: str) -> Any:
    """A dict or list from the command line: JSON, a TOML inline table or array (``{aug_coef = 0.1}``, as in a
    config file), or ``key=value,key2=value2``."""
    s = text.strip()
    if not s.startswith(("{", "[")):
        return _kv_dict(s)
    try:
        return json.loads(s)
    except json.JSONDecodeError:
        import tomllib

        try:
            return tomllib.loads(f"v = {s}")["v"]
        except tomllib.TOMLDecodeError as e:
            raise ValueError(text) from e


def _kv_dict(text: str) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        if "=" not in part:
            raise ValueError(part)
        k, v = part.split("=", 1)
        try:
            out[k.strip()] = json.loads(v)
        except json.JSONDecodeError:
            out[k.strip()] = v.strip()
    return out


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``; tables (``coefs``, ``sweep``) merge key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _read(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise ConfigError(f"config file not found: {path}")
    if path.suffix == ".toml":
        import tomllib

        with open(path, "rb") as f:
            try:
                data = tomllib.load(f)
            except tomllib.TOMLDecodeError as e:
                raise ConfigError(f"{path}: {e}") from None
    elif path.suffix in (".yaml", ".yml"):
        import yaml

        data = yaml.safe_load(path.read_text()) or {}
    else:
        raise ConfigError(f"config file must end in .toml, .yaml or .yml: {path}")
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a table of options")
    return data


def load_file(path: str | Path, _chain: tuple[Path, ...] = ()) -> dict[str, Any]:
    """Read a TOML or YAML config file into a dict of options (not yet validated).

    A file may start from another with ``base = "other.toml"`` (a path relative to the file): its
    options are the base file's, overridden by its own (tables such as ``coefs`` key by key), so a
    variant preset names only what it changes. ``base`` may also list several files, e.g. a task preset
    and a learner: they merge left to right (a later file's options win), then the file's own on top.
    Bases may chain; a cycle is an error."""
    path = Path(path)
    if path.resolve() in _chain:
        raise ConfigError(f"config files include each other: {' -> '.join(map(str, (*_chain, path.resolve())))}")
    data = _read(path)
    parents = data.pop("base", None)
    if parents is None:
        return data
    if isinstance(parents, str):
        parents = [parents]
    if not (isinstance(parents, list) and parents and all(isinstance(b, str) for b in parents)):
        raise ConfigError(f"{path}: 'base' must be the path of a config file or a list of paths, got {parents!r}")
    merged: dict[str, Any] = {}
    for parent in parents:
        merged = _merge(merged, load_file(path.parent / parent, (*_chain, path.resolve())))
    return _merge(merged, data)


def build(options: dict[str, Any], base: Config | None = None) -> Config:
    """Apply ``options`` to ``base`` (default: the defaults), coercing and validating each. A table (``coefs``,
    ``env_options``) merges key by key onto the base's, as a config file's does onto its ``base`` file's, so
    ``--coefs fwd_coef=0.2`` changes that coefficient and keeps the preset's others."""
    cfg = base or Config()
    kw: dict[str, Any] = {}
    for name, value in options.items():
        k = name.replace("-", "_")
        v, cur = coerce(k, value), getattr(cfg, k)
        kw[k] = _merge(cur, v) if isinstance(v, dict) and isinstance(cur, dict) else v
    return cfg.replace(**kw)
