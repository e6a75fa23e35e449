"""Environment registry: presets are TOML files under the top-level ``envs/`` folder.

A preset file names a *family* (a Python class registered in :data:`FAMILIES`) and gives its
static settings (shape-fixing constructor arguments), its traced ``EnvParams`` values and its
default train/test level split::

    name = "GridNav-5x5"
    aliases = ["gridnav"]
    family = "gridnav"
    [static]
    size = 5
    [params]
    max_steps = 20
    [levels]
    num_levels = 50      # training levels (0 = full distribution)
    start_level = 0
    test = "full"        # "full" distribution or the "disjoint" range after the train levels

``make(name, **overrides)`` returns ``(env, params)``; an override may name any static or param
field. Unknown names are errors that list the valid choices and suggest the closest.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import inspect
import os
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from jaxrl_gen.envs.core import Environment
from jaxrl_gen.envs.wrappers import LevelSet

#: family name -> "module:Class"; modules are imported only when a preset of theirs is made.
FAMILIES: dict[str, str] = {
    "gridnav": "jaxrl_gen.envs.gridnav:GridNav",
    "pointmass": "jaxrl_gen.envs.gridnav:PointMass",
    "procgen-maze": "jaxrl_gen.envs.procgen.maze:Maze",
    "procgen-heist": "jaxrl_gen.envs.procgen.heist:Heist",
    "procgen-longmaze": "jaxrl_gen.envs.procgen.longmaze:LongMaze",
    "minigrid-multiroom": "jaxrl_gen.envs.minigrid.multiroom:MultiRoom",
    "minigrid-keycorridor": "jaxrl_gen.envs.minigrid.roomgrid:KeyCorridor",
    "minigrid-obstructedmaze": "jaxrl_gen.envs.minigrid.roomgrid:ObstructedMaze",
}


class UnknownNameError(ValueError):
    """An unknown environment, family or option name; the message lists the valid ones."""


def unknown(kind: str, name: str, valid: list[str]) -> UnknownNameError:
    close = difflib.get_close_matches(name, valid, n=3, cutoff=0.5)
    hint = f" Did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
    return UnknownNameError(f"unknown {kind} {name!r}.{hint} Valid: {', '.join(sorted(valid))}")


def register_family(name: str, target: str) -> None:
    """Register an environment class (``"module:Class"``) under a family name."""
    FAMILIES[name] = target


@dataclass(frozen=True)
class Preset:
    name: str
    family: str
    static: dict[str, Any] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    num_levels: int = 0
    start_level: int = 0
    test: str = "full"
    aliases: tuple[str, ...] = ()
    description: str = ""
    path: str = ""

    def train_levels(self, num_levels: int | None = None, start_level: int | None = None) -> LevelSet:
        n = self.num_levels if num_levels is None else num_levels
        s = self.start_level if start_level is None else start_level
        return LevelSet(n, s)

    def test_levels(self, train: LevelSet, test: str | None = None) -> LevelSet:
        mode = self.test if test is None else test
        if mode == "full":
            return LevelSet(0, 0)
        if mode == "disjoint":
            return LevelSet(0, train.start_level + train.num_levels if train.num_levels else 0)
        raise unknown("test level mode", mode, ["full", "disjoint"])


def envs_dir() -> Path:
    """Where presets live: ``$JAXRL_GEN_ENVS`` or the repository's ``envs/`` folder."""
    env = os.environ.get("JAXRL_GEN_ENVS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "envs"


_PRESET_KEYS = {"name", "family", "static", "params", "levels", "aliases", "description"}


@lru_cache(maxsize=None)
def _load_presets(root: str) -> dict[str, Preset]:
    presets: dict[str, Preset] = {}
    for path in sorted(Path(root).rglob("*.toml")):
        with open(path, "rb") as f:
            data = tomllib.load(f)
        entries = data.get("preset", [data])
        for d in entries:
            extra = set(d) - _PRESET_KEYS
            if extra:
                raise ValueError(f"{path}: unknown preset keys {sorted(extra)}; valid: {sorted(_PRESET_KEYS)}")
            lv = d.get("levels", {})
            p = Preset(
                name=d["name"], family=d["family"], static=dict(d.get("static", {})),
                params=dict(d.get("params", {})), num_levels=int(lv.get("num_levels", 0)),
                start_level=int(lv.get("start_level", 0)), test=lv.get("test", "full"),
                aliases=tuple(d.get("aliases", ())), description=d.get("description", ""), path=str(path),
            )
            for key in (p.name, *p.aliases):
                if key in presets:
                    raise ValueError(f"{path}: env name {key!r} already defined in {presets[key].path}")
                presets[key] = p
    return presets


def presets() -> dict[str, Preset]:
    """Every registered name (preset names and aliases) -> its preset."""
    return _load_presets(str(envs_dir()))


def names() -> list[str]:
    """Canonical preset names (no aliases), sorted."""
    return sorted({p.name for p in presets().values()})


def get_preset(name: str) -> Preset:
    table = presets()
    if name not in table:
        raise unknown("environment", name, list(table))
    return table[name]


def family_class(family: str) -> type[Environment]:
    if family not in FAMILIES:
        raise unknown("environment family", family, list(FAMILIES))
    module, cls = FAMILIES[family].split(":")
    return getattr(importlib.import_module(module), cls)


def make(name: str, **overrides: Any) -> tuple[Environment, Any]:
    """Build the environment ``name`` and its default params, with overrides applied.

    An override key may be a static (constructor) setting or an ``EnvParams`` field.
    """
    p = get_preset(name)
    cls = family_class(p.family)
    static = dict(p.static)
    param_over = dict(p.params)
    env_probe = cls(**static)
    param_fields = {f.name for f in dataclasses.fields(env_probe.default_params)}
    static_fields = set(inspect.signature(cls.__init__).parameters) - {"self"}
    for k, v in overrides.items():
        if k in static_fields:
            static[k] = v
        elif k in param_fields:
            param_over[k] = v
        else:
            raise unknown(f"option for environment {name}", k, sorted(static_fields | param_fields))
    env = cls(**static) if static != p.static else env_probe
    bad = set(param_over) - param_fields
    if bad:
        raise unknown(f"param in preset {p.path}", sorted(bad)[0], sorted(param_fields))
    params = env.default_params.replace(**param_over)
    return env, params
