"""Vectorised hyperparameter sweeps: settings x seeds inside one compiled program.

Spec syntax (command line ``--sweep KEY=SPEC ...`` or a ``[sweep]`` table in a config file):

* grid: ``lr=1e-4,3e-4,1e-3`` (TOML: ``lr = [1e-4, 3e-4, 1e-3]``); list-valued keys take
  bracketed items: ``hidden=[64],[64,64]``;
* random search, ``--sweep-samples N`` draws (TOML: ``samples = N``):
  ``lr=loguniform(1e-5,1e-2)``, ``ent_coef=uniform(0,0.05)``, ``num_epochs=choice(1,3)``
  (TOML: ``lr = {dist = "loguniform", low = 1e-5, high = 1e-2}``); draws are crossed with the grid.

Which keys go where:

* **traced** keys (:data:`jaxrl_gen.config.TRACED`, and ``coefs.NAME`` for algorithm
  coefficients) are vmapped: every setting x seed runs in the same program;
* **static** keys (sizes, network, algorithm variant, env, estimator, ...) change shapes or program
  structure: the sweep is split automatically into one program per combination of them;
* keys that make no sense to sweep (``seed``, ``num_seeds``, ``out``, ``log_every``,
  ``checkpoint_every``) are rejected before anything compiles.

Memory planning: before the full compile, the one-run chunk program is compiled and its
``memory_analysis()`` scaled by the number of runs; a group that would exceed ``max_memory``
(default: the device's memory limit, or 80% of RAM on the CPU) is split into the fewest programs
that fit, padded to equal size so that they share one compile.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.config import FIELDS, TRACED, Config, ConfigError, HParams, build

NOT_SWEEPABLE = ("seed", "num_seeds", "out", "log_every", "checkpoint_every", "devices", "parallel")
DISTS = ("loguniform", "uniform", "choice", "randint")


@dataclass(frozen=True)
class Dim:
    """One swept key: a grid of ``values`` or a random distribution."""

    key: str
    kind: str  # "grid" or one of DISTS
    values: tuple = ()
    low: float = 0.0
    high: float = 0.0

    @property
    def traced(self) -> bool:
        return self.key.startswith("coefs.") or self.key in TRACED

    def sample(self, rng: np.random.Generator) -> Any:
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        if self.kind == "uniform":
            return float(rng.uniform(self.low, self.high))
        if self.kind == "randint":
            return int(rng.integers(int(self.low), int(self.high) + 1))
        return self.values[int(rng.integers(len(self.values)))]


def _split_top(text: str) -> list[str]:
    """Split on commas that are not inside brackets or parentheses."""
    parts, depth, cur = [], 0, ""
    for ch in text:
        depth += ch in "[({"
        depth -= ch in "])}"
        if ch == "," and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    return [p.strip() for p in parts if p.strip()]


def _check_key(key: str) -> None:
    from jaxrl_gen.envs.registry import unknown

    if key.startswith("coefs."):
        if not key[6:]:
            raise ConfigError("sweep key 'coefs.' needs a coefficient name, e.g. coefs.aug_coef")
        return
    if key not in FIELDS:
        raise ConfigError(str(unknown("sweep key", key, [*FIELDS, "coefs.NAME"])))
    if key in NOT_SWEEPABLE:
        raise ConfigError(f"sweep key {key!r} cannot be swept ({'use --num-seeds for seeds' if 'seed' in key else 'it is a run setting'}); "
                          f"not sweepable: {', '.join(NOT_SWEEPABLE)}")


def _coerce(key: str, value: Any) -> Any:
    if key.startswith("coefs."):
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"sweep key {key!r}: {value!r} is not a number") from None
    try:
        return build({key: value}).__getattribute__(key)
    except ConfigError as e:
        raise ConfigError(f"sweep key {key!r}: {e}") from None


def parse_cli(specs: list[str]) -> list[Dim]:
    dims = []
    for spec in specs:
        if "=" not in spec:
            raise ConfigError(f"sweep spec {spec!r} must look like KEY=V1,V2 or KEY=loguniform(LOW,HIGH)")
        key, text = (s.strip() for s in spec.split("=", 1))
        _check_key(key)
        m = re.fullmatch(r"(\w+)\((.*)\)", text)
        if m and m.group(1) in DISTS:
            args = _split_top(m.group(2))
            dims.append(_dist(key, m.group(1), args))
        elif m:
            raise ConfigError(f"sweep key {key!r}: unknown distribution {m.group(1)!r}; valid: {', '.join(DISTS)}")
        else:
            vals = tuple(_coerce(key, v) for v in _split_top(text))
            if not vals:
                raise ConfigError(f"sweep key {key!r} has no values")
            dims.append(Dim(key, "grid", vals))
    _no_dupes(dims)
    return dims


def _dist(key: str, kind: str, args: list[Any]) -> Dim:
    if kind == "choice":
        if not args:
            raise ConfigError(f"sweep key {key!r}: choice() needs values")
        return Dim(key, "choice", tuple(_coerce(key, a) for a in args))
    if len(args) != 2:
        raise ConfigError(f"sweep key {key!r}: {kind}(LOW, HIGH) takes two numbers, got {args}")
    try:
        low, high = float(args[0]), float(args[1])
    except (TypeError, ValueError):
        raise ConfigError(f"sweep key {key!r}: {kind} bounds must be numbers, got {args}") from None
    if kind == "loguniform" and (low <= 0 or high <= 0):
        raise ConfigError(f"sweep key {key!r}: loguniform bounds must be > 0")
    if high < low:
        raise ConfigError(f"sweep key {key!r}: high < low in {kind}({low}, {high})")
    if kind in ("loguniform", "uniform") and not (key.startswith("coefs.") or isinstance(getattr(Config(), key), float)):
        raise ConfigError(f"sweep key {key!r}: {kind} needs a real-valued key; use choice() or a grid")
    _coerce(key, low if kind != "randint" else int(low))
    return Dim(key, kind, (), low, high)


def parse_table(table: dict[str, Any]) -> tuple[list[Dim], int | None]:
    """A config file's ``[sweep]`` table -> (dims, samples)."""
    table = dict(table)
    samples = table.pop("samples", None)
    dims = []
    for key, spec in table.items():
        _check_key(key)
        if isinstance(spec, dict):
            extra = set(spec) - {"dist", "low", "high", "values"}
            if extra or spec.get("dist") not in DISTS:
                raise ConfigError(f"sweep key {key!r}: expected {{dist = one of {', '.join(DISTS)}, low, high}} "
                                  f"or {{dist = 'choice', values = [...]}}, got {spec}")
            args = spec.get("values", []) if spec["dist"] == "choice" else [spec.get("low"), spec.get("high")]
            dims.append(_dist(key, spec["dist"], args))
        elif isinstance(spec, list):
            if not spec:
                raise ConfigError(f"sweep key {key!r} has no values")
            dims.append(Dim(key, "grid", tuple(_coerce(key, v) for v in spec)))
        else:
            dims.append(Dim(key, "grid", (_coerce(key, spec),)))
    _no_dupes(dims)
    return dims, samples


def _no_dupes(dims: list[Dim]) -> None:
    keys = [d.key for d in dims]
    dup = {k for k in keys if keys.count(k) > 1}
    if dup:
        raise ConfigError(f"sweep key(s) given twice: {', '.join(sorted(dup))}")


def expand(dims: list[Dim], samples: int | None, seed: int = 0) -> list[dict[str, Any]]:
    """All settings: the grid product, crossed with ``samples`` random draws (if any dims are random)."""
    grid = [d for d in dims if d.kind == "grid"]
    rand = [d for d in dims if d.kind != "grid"]
    if rand and not samples:
        raise ConfigError("random sweep distributions need --sweep-samples N (or samples = N in [sweep])")
    if samples is not None and samples < 1:
        raise ConfigError(f"sweep samples must be >= 1, got {samples}")
    rng = np.random.default_rng(seed)
    draws = [{d.key: d.sample(rng) for d in rand} for _ in range(samples or 1)] if rand else [{}]
    combos = [dict(zip([d.key for d in grid], vals)) for vals in itertools.product(*[d.values for d in grid])]
    return [{**c, **r} for r in draws for c in combos]


@dataclass
class Group:
    """Settings sharing their static keys: one program (or several, if memory says so)."""

    cfg: Config
    settings: list[int]  # indices into the sweep's settings
    static: dict[str, Any] = field(default_factory=dict)


def group(base: Config, settings: list[dict[str, Any]]) -> list[Group]:
    """Split settings by their static keys; validate each setting's config (traced values included) before
    compiling."""
    from jaxrl_gen.algos.registry import config_for, validate

    groups: dict[str, Group] = {}
    for i, s in enumerate(settings):
        static = {k: v for k, v in s.items() if not (k.startswith("coefs.") or k in TRACED)}
        tag = json.dumps(static, sort_keys=True)
        if tag not in groups:
            cfg = base
            if "algo" in static and static["algo"] != base.algo:
                user = {k: v for k, v in base.to_dict().items() if v != getattr(Config(), k)}
                cfg = config_for(static["algo"], {**user, "algo": static["algo"]})
            cfg = cfg.replace(**static)
            groups[tag] = Group(cfg, [], static)
        validate(with_traced(groups[tag].cfg, s))
        groups[tag].settings.append(i)
    return list(groups.values())


def with_traced(cfg: Config, setting: dict[str, Any]) -> Config:
    """``cfg`` with a setting's traced values: its TRACED keys, and its ``coefs.NAME`` merged into ``coefs``."""
    coefs = {**cfg.coefs, **{k[6:]: v for k, v in setting.items() if k.startswith("coefs.")}}
    return cfg.replace(coefs=coefs, **{k: v for k, v in setting.items() if k in TRACED})


def hparams_for(cfg: Config, settings: list[dict[str, Any]], idx: list[int], num_seeds: int) -> tuple[HParams, list[dict]]:
    """HParams batch (settings x seeds) and the run descriptions of one group."""
    per_run, info = [], []
    for s_i in idx:
        s = settings[s_i]
        c = with_traced(cfg, s)
        for seed in range(num_seeds):
            per_run.append(HParams.from_config(c))
            info.append({"setting": s_i, "seed": cfg.seed + seed, "params": s})
    hp = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *per_run)
    for i, r in enumerate(info):
        r["run"] = i
    return hp, info


def device_memory() -> int:
    """Bytes the default device can hold (GPU: its allocator limit; CPU: 80% of RAM)."""
    stats = jax.devices()[0].memory_stats() or {}
    if "bytes_limit" in stats:
        return int(stats["bytes_limit"])
    return int(0.8 * os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def program_bytes(cfg: Config, num_runs: int) -> int:
    """Device bytes of the chunk program for ``num_runs`` runs, from XLA's memory analysis."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys

    tr = Trainer(cfg)
    hp = batch_hparams(cfg, num_runs)
    state = jax.eval_shape(tr.init, run_keys(cfg, num_runs), hp)
    m = tr.chunk.lower(state, hp, jnp.int32(0)).compile().memory_analysis()
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
               - m.alias_size_in_bytes + m.generated_code_size_in_bytes)


def plan(cfg: Config, num_runs: int, max_memory: int, num_devices: int = 1) -> tuple[int, int, int]:
    """``(programs, runs_per_program, bytes_per_run)``: the fewest equal programs that fit.

    ``max_memory`` is per device; with several devices the runs of a program are split across
    them, so a program holds ``num_devices`` times as many, rounded to a multiple of the devices."""
    if num_runs == 1:
        return 1, 1, 0
    per_run = max(1, program_bytes(cfg, 1))
    fit = max(1, max_memory // per_run) * num_devices
    programs = math.ceil(num_runs / fit)
    per = math.ceil(num_runs / programs)
    return programs, math.ceil(per / num_devices) * num_devices if num_runs >= num_devices else per, per_run


def parse_memory(text: str) -> int:
    m = re.fullmatch(r"\s*([\d.]+)\s*([kmgt]?i?b?)?\s*", text.lower())
    if not m:
        raise ConfigError(f"--max-memory {text!r}: expected a size like 512M, 8G or 1000000")
    unit = (m.group(2) or "").rstrip("b").rstrip("i")
    return int(float(m.group(1)) * {"": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}[unit])


def run_sweep(base: Config, dims: list[Dim], samples: int | None, out: str | Path, max_memory: int | None = None,
              resume: bool = False, progress: bool = True) -> dict[str, Any]:
    """Plan, then train every program into ``out/part-NNN``; ``out/sweep.json`` describes it."""
    from jaxrl_gen.launch import train_run
    from jaxrl_gen.rundir import RunDir

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta_path = out / "sweep.json"
    if resume:
        meta = json.loads(meta_path.read_text())
        settings = meta["settings"]
    else:
        settings = expand(dims, samples, base.seed)
        groups = group(base, settings)
        from jaxrl_gen.sharding import resolve_devices

        limit = max_memory or device_memory()
        n_dev = len(resolve_devices(base.devices))
        parts = []
        for g in groups:
            n_runs = len(g.settings) * base.num_seeds
            programs, per, per_bytes = plan(g.cfg, n_runs, limit, n_dev)
            for p in range(programs):
                parts.append({"config": g.cfg.to_dict(), "static": g.static, "settings": g.settings,
                              "runs": [p * per, min((p + 1) * per, n_runs)], "runs_per_program": per,
                              "estimated_bytes": per * per_bytes})
        meta = {"settings": settings, "parts": parts, "num_seeds": base.num_seeds, "max_memory": limit,
                "dims": [d.__dict__ for d in dims], "samples": samples}
        meta_path.write_text(json.dumps(meta, indent=2, default=list))
    print(f"[sweep] {len(settings)} setting(s) x {base.num_seeds} seed(s) in {len(meta['parts'])} program(s) -> {out}")
    summaries = []
    for k, part in enumerate(meta["parts"]):
        cfg = build(part["config"])
        hp, info = hparams_for(cfg, settings, part["settings"], meta["num_seeds"])
        lo, hi = part["runs"]
        sel = list(range(lo, hi)) + [hi - 1] * (part["runs_per_program"] - (hi - lo))  # pad to one shape
        hp = jax.tree_util.tree_map(lambda x: x[jnp.asarray(sel)], hp)
        info = [dict(info[i], run=j, pad=j >= hi - lo) for j, i in enumerate(sel)]
        pdir = out / f"part-{k:03d}"
        rd = RunDir(pdir)
        if resume and rd.finished():
            continue
        s = train_run(cfg, pdir, resume=resume and rd.has_checkpoint(), progress=progress, hparams=hp, run_info=info)
        summaries.append(s)
        if s.interrupted:
            return {"interrupted": True, "dir": out, "settings": settings}
    return {"interrupted": False, "dir": out, "settings": settings, "parts": meta["parts"]}
