"""The run directory: resolved config, metrics (JSONL, flushed per chunk), checkpoints and plots.

Layout::

    RUN/config.json          the resolved configuration
    RUN/metrics.jsonl        one row per logged update per run (seed); evaluation columns on the
                             last update of each chunk
    RUN/checkpoint/state.msgpack, meta.json   the whole training state (flax serialization),
                             written atomically (temp file + rename) so a crash keeps the last one
    RUN/learning_curve.png   mean +- std over seeds, train and held-out returns
    RUN/lock                 {"pid", "host"} of the process training into RUN, while it runs
"""

from __future__ import annotations

import gzip
import json
import math
import os
import socket
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from jaxrl_gen.config import Config, ConfigError, build


class RunDirBusy(ConfigError):
    """Another live process is training into this run directory: two writers would interleave
    their metrics rows and overwrite each other's checkpoints."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, under another user
        return True
    return True


def _clean(v: Any) -> Any:
    v = float(v)
    return None if math.isnan(v) or math.isinf(v) else v


def _atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename, making missing parents."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def sweep_parts(path: str | Path) -> list[Path]:
    """The program folders (``part-NNN/``, each a run directory) of a sweep folder, in order: what
    :func:`jaxrl_gen.sweep.run_sweep` writes beside its ``sweep.json``. ``[]`` where ``path`` is no sweep folder."""
    path = Path(path)
    if not (path / "sweep.json").exists():
        return []
    return sorted(p for p in path.glob("part-*") if p.is_dir())


def read_config_dict(run_dir: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``run_dir/config.json`` as written by :meth:`RunDir.write_config`: the training config as a plain
    dict, and the file's other entries. Builds nothing (cheap, for readers of finished runs); errors name the folder."""
    path = Path(run_dir)
    p = path / "config.json"
    if not p.exists():
        raise FileNotFoundError(f"{path} is not a run directory (no config.json)")
    data = json.loads(p.read_text())
    if "config" not in data:
        raise ValueError(f"{p} has no 'config' entry (keys: {sorted(data)}): not a run directory")
    return data.pop("config"), data


def read_metrics(run_dir: str | Path) -> list[dict[str, Any]]:
    """The rows of ``run_dir/metrics.jsonl``, or of ``metrics.jsonl.gz`` where only that is there (how
    ``experiments/results/`` keeps finished runs); ``[]`` if there is neither. Creates nothing."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.exists() and path.with_name("metrics.jsonl.gz").exists():
        return _read_jsonl(path.with_name("metrics.jsonl.gz"))
    return _read_jsonl(path)


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    if not path.exists():
        return []
    text = gzip.decompress(path.read_bytes()).decode() if path.suffix == ".gz" else path.read_text()
    rows = []
    for line in text.splitlines():
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            break  # a line cut by a crash: everything before it is kept
    return rows


class RunDir:
    """One run's directory: its lock, config, metrics rows and checkpoint. Opening one creates
    nothing; the directory is made by the first write (the lock, the config, metrics rows or a
    checkpoint), so reading a mistyped path fails without leaving an empty folder behind."""

    def __init__(self, path: str | Path):
        self.path = Path(path)

    @property
    def metrics_path(self) -> Path:
        return self.path / "metrics.jsonl"

    # ---------------------------------------------------------------- lock
    def _lock_owner(self) -> tuple[int, str] | None:
        """``(pid, host)`` written in ``RUN/lock``; None if there is none or it cannot be read
        (cut short by a crash, or being written)."""
        try:
            owner = json.loads((self.path / "lock").read_text())
            return int(owner["pid"]), str(owner["host"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def acquire(self) -> None:
        """Take ``RUN/lock`` for this process, or raise ``RunDirBusy`` naming the process that holds
        it. A lock left by a process that is gone (a crash, a kill -9) or unreadable is taken over;
        one written on another host (a run directory copied between machines) is taken over with a
        warning, as that process cannot be checked from here."""
        self.path.mkdir(parents=True, exist_ok=True)
        path, host = self.path / "lock", socket.gethostname()
        for _ in range(3):
            try:
                fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pid, owner_host = self._lock_owner() or (-1, host)
                if owner_host == host and pid != os.getpid() and pid > 0 and _alive(pid):
                    raise RunDirBusy(f"{self.path} is in use: process {pid} is training into it (stop that "
                                     "process first, or give this run another directory)") from None
                if owner_host != host:
                    print(f"[jaxrl_gen] {path}: taking over a lock left by process {pid} on host {owner_host}",
                          file=sys.stderr)
                path.unlink(missing_ok=True)
                continue
            with os.fdopen(fd, "w") as f:
                json.dump({"pid": os.getpid(), "host": host}, f)
            return
        raise RunDirBusy(f"{path}: could not take the lock (another process keeps taking it)")

    def release(self) -> None:
        """Remove ``RUN/lock`` if this process holds it."""
        owner = self._lock_owner()
        if owner is not None and owner[0] == os.getpid():
            (self.path / "lock").unlink(missing_ok=True)

    @contextmanager
    def locked(self) -> Iterator[None]:
        """Hold ``RUN/lock`` for the body (``acquire``, then ``release`` however the body ends)."""
        self.acquire()
        try:
            yield
        finally:
            self.release()

    # ---------------------------------------------------------------- config
    def write_config(self, cfg: Config, extra: dict[str, Any] | None = None) -> None:
        data = {"config": cfg.to_dict(), **(extra or {})}
        _atomic_write(self.path / "config.json", json.dumps(data, indent=2).encode())

    def read_config(self) -> tuple[Config, dict[str, Any]]:
        cfg, extra = read_config_dict(self.path)
        return build(cfg), extra

    # ---------------------------------------------------------------- metrics
    def append_metrics(self, rows: list[dict[str, Any]]) -> None:
        self.path.mkdir(parents=True, exist_ok=True)
        with open(self.metrics_path, "a") as f:
            for r in rows:
                f.write(json.dumps(r) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def read_metrics(self) -> list[dict[str, Any]]:
        """This live run's rows (``metrics.jsonl`` only: a resume rewrites that file)."""
        return _read_jsonl(self.metrics_path)

    def truncate_metrics(self, before_update: int) -> None:
        """Keep only rows of updates ``< before_update`` (those covered by the checkpoint)."""
        rows = [r for r in self.read_metrics() if r["update"] < before_update]
        _atomic_write(self.metrics_path, "".join(json.dumps(r) + "\n" for r in rows).encode())

    # ---------------------------------------------------------------- checkpoints
    def save_checkpoint(self, state: Any, meta: dict[str, Any]) -> None:
        state = jax.device_get(state)
        _atomic_write(self.path / "checkpoint" / "state.msgpack", serialization.to_bytes(state))
        _atomic_write(self.path / "checkpoint" / "meta.json", json.dumps(meta).encode())

    def has_checkpoint(self) -> bool:
        return (self.path / "checkpoint" / "meta.json").exists()

    def finished(self) -> bool:
        """Whether the checkpoint covers every chunk of the stored config's budget (an interrupted run,
        or one without a checkpoint, is not finished; ``--resume --total-steps`` can still extend one)."""
        if not self.has_checkpoint():
            return False
        return int(self.checkpoint_meta()["next_chunk"]) >= self.read_config()[0].num_chunks

    def checkpoint_meta(self) -> dict[str, Any]:
        """The checkpoint's ``{"next_chunk", "update"}``: the first chunk and update it has not trained."""
        return json.loads((self.path / "checkpoint" / "meta.json").read_text())

    def load_checkpoint(self, template: Any) -> tuple[Any, dict[str, Any]]:
        """The saved state in ``template``'s structure. Top-level fields that a newer version added
        (absent from an older checkpoint) keep the template's (freshly initialised) values; an abstract
        template's (``jax.eval_shape``) give zeros, as init writes for such running statistics."""
        meta = self.checkpoint_meta()
        saved = serialization.msgpack_restore((self.path / "checkpoint" / "state.msgpack").read_bytes())
        fresh = serialization.to_state_dict(template)
        if isinstance(saved, dict) and isinstance(fresh, dict):
            concrete = lambda x: np.zeros(x.shape, x.dtype) if isinstance(x, jax.ShapeDtypeStruct) else x
            added = {k: jax.tree_util.tree_map(concrete, v) for k, v in fresh.items() if k not in saved}
            saved = {**added, **saved}
        return serialization.from_state_dict(template, saved), meta


def chunk_rows(metrics: dict[str, np.ndarray], evals: dict[str, np.ndarray], start_update: int,
               steps_per_update: int, run_info: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Flatten one chunk's ``[K, runs]`` metrics and ``[runs]`` evaluations into rows."""
    k = next(iter(metrics.values())).shape[0]
    rows = []
    for i in range(k):
        update = start_update + i
        for r, info in enumerate(run_info):
            if info.get("pad"):
                continue  # a padding copy of a run, there to keep one program shape
            row = {"update": update, "env_steps": (update + 1) * steps_per_update,
                   **{k: v for k, v in info.items() if k != "pad"}}
            row.update({n: _clean(v[i, r]) for n, v in metrics.items()})
            if i == k - 1:
                row.update({n: _clean(v[r]) for n, v in evals.items()})
            rows.append(row)
    return rows
