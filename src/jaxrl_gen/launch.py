"""The thin Python loop around the compiled chunks: progress, metrics, checkpoints, resume, branches
and clean interruption (SIGINT/SIGTERM finish the chunk in flight, checkpoint and exit)."""

from __future__ import annotations

import shutil
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
from jaxrl_gen.config import TRACED, Config, ConfigError, HParams, build, flags
from jaxrl_gen.plots import learning_curve
from jaxrl_gen.rundir import RunDir, chunk_rows


@dataclass
class Summary:
    run_dir: Path
    updates: int
    env_steps: int
    final: dict[str, float] = field(default_factory=dict)
    interrupted: bool = False
    seconds: float = 0.0


class _Interrupt:
    """Turns SIGINT/SIGTERM into a flag checked between chunks (a second signal aborts)."""

    def __init__(self) -> None:
        self.flag = False
        self._old: dict[int, Any] = {}

    def _handle(self, signum, frame):
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True
        print(f"\n[jaxrl_gen] signal {signum}: finishing the current chunk, then checkpointing", file=sys.stderr)

    def __enter__(self):
        for s in (signal.SIGINT, signal.SIGTERM):
            try:
                self._old[s] = signal.signal(s, self._handle)
            except ValueError:  # not in the main thread
                pass
        return self

    def __exit__(self, *exc):
        for s, h in self._old.items():
            signal.signal(s, h)


class Progress:
    """One status line on stderr: updates/s, env-steps/s and the latest returns."""

    def __init__(self, total: int, enabled: bool = True):
        self.total, self.enabled, self.last = total, enabled, 0.0

    def show(self, done: int, new_updates: int, dt: float, steps_per_update: int, runs: int, latest: dict[str, float]) -> None:
        now = time.time()
        if not self.enabled or (done < self.total and now - self.last < 1.0):
            return
        self.last = now
        width = 24
        fill = int(width * done / max(self.total, 1))
        ups = new_updates / max(dt, 1e-9)
        parts = [f"[{'#' * fill}{'.' * (width - fill)}] {done}/{self.total} upd",
                 f"{ups:,.1f} upd/s", f"{ups * steps_per_update * runs:,.0f} env-steps/s"]
        for k, label in (("train/episode_return", "train"), ("eval_train/return", "eval-train"), ("eval_test/return", "test")):
            if k in latest and latest[k] is not None and not np.isnan(latest[k]):
                parts.append(f"{label} {latest[k]:.3f}")
        end = "\n" if done >= self.total or not sys.stderr.isatty() else ""
        print("\r" + " | ".join(parts), end=end, file=sys.stderr, flush=True)


def default_run_dir(cfg: Config) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{cfg.env}-{cfg.algo}-{stamp}"


def _mean(rows: list[dict[str, Any]], key: str) -> float:
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else float("nan")


def extended(cfg: Config, total_steps: int) -> Config:
    """``cfg`` with a larger frame budget, for ``--resume DIR --total-steps N`` and
    ``train_run(..., resume=True)``. Only a constant learning rate gives the same training as a run
    started with the larger budget (the linear schedule decays over ``total_steps``), so other
    schedules are refused."""
    if total_steps == cfg.total_steps:
        return cfg
    if total_steps < cfg.total_steps:
        raise ConfigError(f"--total-steps {total_steps} on --resume: a run can only be extended "
                          f"(its budget is {cfg.total_steps})")
    if cfg.lr_schedule != "constant":
        raise ConfigError(f"--total-steps on --resume: this run's lr_schedule is {cfg.lr_schedule!r}, which decays "
                          f"over its total_steps ({cfg.total_steps}); only runs with lr_schedule 'constant' "
                          "can be extended")
    return cfg.replace(total_steps=total_steps)


#: what a branch may change: the traced hyperparameters and the traced coefficients (``coefs``) enter the
#: program as data, so the checkpoint's state fits them as it is; ``devices`` is where the branch trains
BRANCH_OPTIONS = (*TRACED, "coefs", "devices")


def branch(src: str | Path, dst: str | Path, changes: dict[str, Any]) -> Config:
    """Start a new run directory ``dst`` from the checkpoint of the run in ``src``, with ``changes`` (option name
    -> value, as on the command line) made to its stored config; returns that config. ``train_run(cfg, dst,
    resume=True)`` then trains the branch on from the checkpoint's update, so one run's training can be split into
    what-ifs (a bonus switched off at 70M frames, a smaller entropy bonus after a solve) without retraining the
    shared start. ``dst`` gets the checkpoint, the metrics rows it covers (identical in both runs) and a
    ``config.json`` whose ``branch`` entry records the source, the update and each change (old, new).
    Only :data:`BRANCH_OPTIONS` may change; a sweep's runs (their settings live in ``sweep.json``) cannot be
    branched. Every error is raised before anything is written or compiled."""
    from jaxrl_gen.algos.registry import validate

    src_rd, dst_rd = RunDir(src), RunDir(dst)
    if (src_rd.path / "sweep.json").exists() or (src_rd.path.parent / "sweep.json").exists():
        raise ConfigError(f"{src_rd.path} is a sweep folder or one of its programs: its runs' settings live in "
                          "sweep.json, so branching them is not supported; branch a run trained without --sweep")
    if not src_rd.has_checkpoint():
        raise FileNotFoundError(f"{src_rd.path}: no checkpoint to branch from")
    if dst_rd.path.resolve() == src_rd.path.resolve():
        raise ConfigError(f"the branch needs a directory of its own, not {src_rd.path} (give --out NEW_DIR)")
    if (dst_rd.path / "config.json").exists() or dst_rd.has_checkpoint():
        raise ConfigError(f"{dst_rd.path} already holds a run; give the branch a new directory")
    bad = sorted(set(changes) - set(BRANCH_OPTIONS))
    if bad:
        raise ConfigError(f"a branch keeps its source's shapes and program, so {flags(bad)} cannot change; "
                          f"a branch may change: {flags(BRANCH_OPTIONS)}")
    stored, extra = src_rd.read_config()
    cfg = build(changes, stored).replace(out=str(dst_rd.path))
    validate(cfg)
    meta = src_rd.checkpoint_meta()
    changed = {k: [getattr(stored, k), getattr(cfg, k)] for k in changes if getattr(stored, k) != getattr(cfg, k)}
    origin = {"from": str(src_rd.path), "update": int(meta["update"]), "changed": changed}
    if "branch" in extra:  # a branch of a branch keeps the earlier ones' records
        origin["earlier"] = extra["branch"]
    (dst_rd.path / "checkpoint").mkdir(parents=True, exist_ok=True)
    for name in ("state.msgpack", "meta.json"):  # the state first: the meta file marks a checkpoint as there
        shutil.copyfile(src_rd.path / "checkpoint" / name, dst_rd.path / "checkpoint" / name)
    if src_rd.metrics_path.exists():
        shutil.copyfile(src_rd.metrics_path, dst_rd.metrics_path)
    dst_rd.truncate_metrics(int(meta["update"]))  # the rows the checkpoint covers, as a resume keeps them
    dst_rd.write_config(cfg, {**extra, "branch": origin})
    return cfg


def train_run(cfg: Config, run_dir: str | Path | None = None, resume: bool = False, progress: bool = True,
              hparams: HParams | None = None, run_info: list[dict[str, Any]] | None = None,
              stop_after_chunks: int | None = None) -> Summary:
    """Train ``cfg`` (``num_seeds`` runs, or the runs of ``hparams``) into ``run_dir``.

    With ``resume``, the state is restored from the directory's checkpoint and training continues
    from the chunk after it; metrics logged after that checkpoint are dropped and recomputed, so a
    resumed run's metrics equal an uninterrupted run's. A larger ``cfg.total_steps`` than the stored
    one extends the run (constant learning rate only: ``extended`` refuses the rest before compiling).
    ``stop_after_chunks`` stops early (tests). The directory is locked while training (``RUN/lock``):
    another process already training into it raises ``RunDirBusy`` before anything compiles.
    """
    t_start = time.time()
    rd = RunDir(run_dir or cfg.out or default_run_dir(cfg))
    with rd.locked():  # before anything compiles: a second writer into one directory is refused at once
        if resume:
            if not rd.has_checkpoint():
                raise FileNotFoundError(f"{rd.path}: no checkpoint to resume from")
            stored, extra = rd.read_config()
            extended(stored, cfg.total_steps)
        trainer = Trainer(cfg)
        hp = batch_hparams(cfg) if hparams is None else hparams
        n_runs = int(jax.tree_util.tree_leaves(hp)[0].shape[0])
        if run_info is None:
            run_info = [{"run": i, "seed": cfg.seed + i, "setting": 0} for i in range(n_runs)]
        keys = run_keys(cfg, n_runs) if hparams is None else jax.vmap(jax.random.PRNGKey)(
            jnp.asarray([r["seed"] for r in run_info]))
        from jaxrl_gen.sharding import Placement, choose_layout, resolve_devices

        devices = resolve_devices(cfg.devices)
        layout = choose_layout(cfg.parallel, len(devices), n_runs, cfg.num_envs)
        place = Placement(devices, layout, cfg.num_envs)
        state = trainer.init(keys, hp)
        start_chunk = 0
        if resume:
            state, meta = rd.load_checkpoint(state)
            start_chunk = int(meta["next_chunk"])
            rd.truncate_metrics(start_chunk * cfg.log_every)
            if stored.total_steps != cfg.total_steps:  # extended: later resumes keep the new budget
                rd.write_config(stored.replace(total_steps=cfg.total_steps), {**extra, "num_updates": trainer.num_updates})
        else:
            rd.write_config(cfg, {"runs": run_info, "train_levels": vars(trainer.train_levels),
                                  "test_levels": vars(trainer.test_levels), "num_updates": trainer.num_updates,
                                  "devices": [str(d) for d in devices], "layout": layout})
            if rd.metrics_path.exists():
                rd.metrics_path.unlink()
        state, hp = place.put(state, hp)
        state_sh = place.state_shardings(state)
        bar = Progress(trainer.num_updates, progress)
        interrupted = False
        last_rows: list[dict[str, Any]] = []
        done_chunks = start_chunk  # a resumed run that had finished runs no chunk
        with _Interrupt() as stop:
            for chunk_i in range(start_chunk, cfg.num_chunks):
                t0 = time.time()
                start = chunk_i * cfg.log_every
                state, metrics, evals = trainer.chunk(state, hp, jnp.asarray(start, jnp.int32))
                state = jax.device_put(state, state_sh)  # keep one layout, so the chunk compiles once
                metrics, evals = jax.device_get((metrics, evals))
                last_rows = chunk_rows(metrics, evals, start, trainer.steps_per_update, run_info)
                rd.append_metrics(last_rows)
                done_chunks = chunk_i + 1
                if done_chunks % cfg.checkpoint_every == 0 or done_chunks == cfg.num_chunks or stop.flag:
                    rd.save_checkpoint(state, {"next_chunk": done_chunks, "update": done_chunks * cfg.log_every})
                tail = last_rows[-n_runs:]
                latest = {k: _mean(tail, k) for k in ("train/episode_return", "eval_train/return", "eval_test/return")}
                bar.show(done_chunks * cfg.log_every, cfg.log_every, time.time() - t0, trainer.steps_per_update, n_runs, latest)
                if stop.flag or (stop_after_chunks is not None and done_chunks - start_chunk >= stop_after_chunks):
                    interrupted = stop.flag or done_chunks < cfg.num_chunks
                    break
        rows = rd.read_metrics()
        try:
            learning_curve(rows, rd.path / "learning_curve.png", f"{cfg.algo} on {cfg.env}")
        except Exception as e:  # a plot must never cost the metrics
            print(f"[jaxrl_gen] could not plot: {e}", file=sys.stderr)
        last_update = max((r["update"] for r in rows), default=0)  # once: inside the filter it was O(rows^2)
        final_tail = [r for r in rows if r["update"] == last_update]
        final = {k: _mean(final_tail, k) for k in ("train/episode_return", "eval_train/return", "eval_test/return",
                                                  "eval_train/success", "eval_test/success")}
        updates = done_chunks * cfg.log_every
        return Summary(rd.path, updates, updates * trainer.steps_per_update, final, interrupted, time.time() - t_start)
