"""The CLI and the run directory: bad input, --help, metrics, resume, interruption."""

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from flax import serialization
from conftest import TINY, tiny

from jaxrl_gen.config import ConfigError
from jaxrl_gen.launch import train_run
from jaxrl_gen.run import main
from jaxrl_gen.rundir import RunDir

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, timeout=120):
    return subprocess.run([sys.executable, "-m", "jaxrl_gen.run", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT)


@pytest.mark.parametrize("args, needle", [
    (["--env", "GridNav-5x6"], "Did you mean 'GridNav-5x5'"),
    (["--algo", "ppoo"], "Valid: impala, ppo, ppo-lstm"),
    (["--num-envs", "0"], "'num_envs' must be >= 1"),
    (["--total-steps", "-5"], "'total_steps' must be >= 1"),
    (["--num-envs", "6", "--num-steps", "5", "--num-minibatches", "4"], "not divisible by num_minibatches=4"),
    (["--lr", "fast"], "cannot read 'fast' as float"),
    (["--cell", "transformer"], "not one of none, lstm, gru"),
    (["--env-options", "sise=3"], "Did you mean 'size'"),
    (["--coefs", "fwd_coeff=1.0"], "Did you mean 'fwd_coef'"),
    (["--truncation-bootstrap", "2"], "'truncation_bootstrap' must be in [0, 1]"),
    (["--sweep", "coefs.int_lrr=1e-4,1e-3"], "Did you mean 'int_lr'"),
])
def test_bad_input_exits_2_before_compiling(args, needle, capsys, monkeypatch):
    import jaxrl_gen.algos.core as core

    monkeypatch.setattr(core.Trainer, "__init__", lambda *a, **k: pytest.fail("must fail before building"))
    assert main(args) == 2
    assert needle in capsys.readouterr().err


def test_config_file_typo_and_unknown_option(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('env = "gridnav"\nlearning_rate = 0.1\n')
    assert main(["--config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "unknown option 'learning_rate'" in err and "lr" in err
    yml = tmp_path / "bad.yaml"
    yml.write_text("num_epochs: three\n")
    assert main(["--config", str(yml)]) == 2
    assert "cannot read 'three' as int" in capsys.readouterr().err
    assert main(["--config", str(tmp_path / "missing.toml")]) == 2


def test_resume_from_a_mistyped_path_exits_2_and_creates_nothing(tmp_path, capsys):
    typo = tmp_path / "runs" / "mine-typo"
    assert main(["--resume", str(typo)]) == 2
    assert "is not a run directory (no config.json)" in capsys.readouterr().err
    assert not (tmp_path / "runs").exists()
    assert not RunDir(typo).finished() and not RunDir(typo).has_checkpoint() and not typo.exists()


def test_unknown_flag_exits_2():
    r = _cli("--learning-rate", "0.1", timeout=60)
    assert r.returncode == 2 and "unrecognized arguments" in r.stderr


def test_help_lists_algorithms_envs_and_defaults():
    r = _cli("--help", timeout=60)
    assert r.returncode == 0
    for s in ("impala", "ppo-lstm", "GridNav-5x5", "PointMass-v0", "--num-seeds", "default: 0.0025", "traced"):
        assert s in r.stdout, s


def test_config_file_and_cli_override(tmp_path):
    from jaxrl_gen.run import resolve

    f = tmp_path / "c.yaml"
    f.write_text("algo: impala\nnum_envs: 8\nlr: 0.01\n")
    cfg, _ = resolve(["--config", str(f), "--lr", "0.02"])
    assert cfg.algo == "impala" and cfg.num_envs == 8 and cfg.lr == 0.02
    assert cfg.advantage == "vtrace"  # the algorithm's defaults sit under the file's options


@pytest.mark.parametrize("flag", ["{fwd_coef = 0.2, inv_coef = 0.8}", '{"fwd_coef": 0.2, "inv_coef": 0.8}',
                                  "fwd_coef=0.2,inv_coef=0.8"])
def test_cli_tables_merge_onto_the_config_files(tmp_path, flag):
    from jaxrl_gen.run import resolve

    f = tmp_path / "c.toml"
    f.write_text('bonus = "icm"\nint_coef = 0.1\ncoefs = { fwd_coef = 10.0, inv_coef = 0.1, int_lr = 0.0001 }\n')
    cfg, _ = resolve(["--config", str(f), "--coefs", flag])  # the help's TOML form, JSON, or key=value
    assert cfg.coefs == {"fwd_coef": 0.2, "inv_coef": 0.8, "int_lr": 0.0001}  # the file's int_lr is kept
    with pytest.raises(ConfigError, match="cannot read '{fwd_coef = }' as dict"):
        resolve(["--config", str(f), "--coefs", "{fwd_coef = }"])


def _rows(path):
    return [json.loads(l) for l in (Path(path) / "metrics.jsonl").read_text().splitlines()]


def test_run_dir_and_resume_reproduce_uninterrupted_run(tmp_path):
    cfg = tiny(num_seeds=2, total_steps=4 * 8 * 6)
    full = train_run(cfg, tmp_path / "full", progress=False)
    assert (full.run_dir / "learning_curve.png").stat().st_size > 1000
    assert json.loads((full.run_dir / "config.json").read_text())["config"]["num_seeds"] == 2
    last = [r for r in _rows(tmp_path / "full") if r["update"] == max(q["update"] for q in _rows(tmp_path / "full"))]
    assert len(last) == 2 and full.final["train/episode_return"] == pytest.approx(
        sum(r["train/episode_return"] for r in last) / 2)  # the summary's final values: the last update's rows
    part = train_run(cfg, tmp_path / "part", progress=False, stop_after_chunks=1)
    assert part.interrupted and len(_rows(tmp_path / "part")) == 2 * cfg.log_every
    assert RunDir(full.run_dir).finished() and not RunDir(tmp_path / "part").finished()
    again = train_run(cfg, full.run_dir, resume=True, progress=False)  # a finished run: nothing to do
    assert (again.updates, again.env_steps, again.interrupted) == (full.updates, full.env_steps, False)
    assert len(_rows(full.run_dir)) == 2 * 6 and again.final == pytest.approx(full.final, nan_ok=True)
    # a partial, later chunk's rows left by a crash are recomputed on resume
    with open(tmp_path / "part" / "metrics.jsonl", "a") as f:
        f.write(json.dumps({"update": 99, "env_steps": 0, "run": 0}) + "\n{broken")
    # a checkpoint from before a TrainState field existed resumes, with that field freshly initialised
    ckpt = tmp_path / "part" / "checkpoint" / "state.msgpack"
    saved = serialization.msgpack_restore(ckpt.read_bytes())
    del saved["mix_stats"], saved["mix_acc"]
    ckpt.write_bytes(serialization.msgpack_serialize(saved))
    resumed = train_run(cfg, tmp_path / "part", resume=True, progress=False)
    assert not resumed.interrupted and RunDir(tmp_path / "part").finished()
    a, b = _rows(tmp_path / "full"), _rows(tmp_path / "part")
    assert len(a) == len(b) == 2 * 6
    for ra, rb in zip(a, b):
        assert ra.keys() == rb.keys()
        for k in ra:
            if ra[k] is None:
                assert rb[k] is None, k
            else:
                assert ra[k] == rb[k], (k, ra[k], rb[k])


def test_run_dir_lock_refuses_a_live_writer_and_takes_over_a_dead_ones(tmp_path, capsys, monkeypatch):
    import jaxrl_gen.algos.core as core
    from jaxrl_gen.rundir import RunDirBusy

    rd, lock = RunDir(tmp_path / "run"), tmp_path / "run" / "lock"
    lock.parent.mkdir()
    here = socket.gethostname()
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock.write_text(json.dumps({"pid": other.pid, "host": here}))
        monkeypatch.setattr(core.Trainer, "__init__", lambda *a, **k: pytest.fail("must fail before building"))
        with pytest.raises(RunDirBusy, match=f"process {other.pid} is training into it"):
            train_run(tiny(), rd.path, progress=False)
        assert json.loads(lock.read_text())["pid"] == other.pid  # the live owner's lock is left alone
        rd.release()  # not ours: kept
        assert lock.exists()
    finally:
        other.kill()
        other.wait()
    rd.acquire()  # its process is gone: taken over
    assert json.loads(lock.read_text()) == {"pid": os.getpid(), "host": here}
    rd.release()
    assert not lock.exists()
    lock.write_text(json.dumps({"pid": 1, "host": "elsewhere"}))  # copied from another machine
    rd.acquire()
    assert "lock left by process 1 on host elsewhere" in capsys.readouterr().err
    lock.write_text("{cut")  # a lock file cut short by a crash
    rd.acquire()
    assert json.loads(lock.read_text())["pid"] == os.getpid()
    rd.release()


def test_sigint_mid_run_leaves_a_resumable_run_dir(tmp_path, capsys):
    out = tmp_path / "run"
    opts = {**TINY, "total_steps": 4 * 8 * 400, "log_every": 2}
    args = [f"--{k.replace('_', '-')}={json.dumps(v) if isinstance(v, list) else v}" for k, v in opts.items()]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([sys.executable, "-m", "jaxrl_gen.run", *args, "--out", str(out), "--no-progress"],
                         cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (out / "checkpoint" / "meta.json").exists():
        time.sleep(0.2)
    assert (out / "checkpoint" / "meta.json").exists(), p.stderr.read() if p.poll() is not None else "no checkpoint"
    # while it trains, a second process into the same directory is refused at once
    assert json.loads((out / "lock").read_text())["pid"] == p.pid
    assert main(["--resume", str(out), "--no-progress"]) == 2
    assert f"is in use: process {p.pid} is training into it" in capsys.readouterr().err
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == 130, stderr
    assert not (out / "lock").exists()
    assert "interrupted" in stdout
    meta = json.loads((out / "checkpoint" / "meta.json").read_text())
    rows = _rows(out)
    assert rows and max(r["update"] for r in rows) == meta["update"] - 1
    r = _cli("--resume", str(out), "--no-progress", timeout=300)
    assert r.returncode == 0, r.stderr
    rows = _rows(out)
    assert sorted({x["update"] for x in rows}) == list(range(400))


def test_several_seeds_of_a_while_loop_generator_finish_on_the_cpu(tmp_path):
    """Regression: XLA's CPU concurrency-optimised scheduler deadlocked the vmapped MultiRoom
    generator (a lax.while_loop) with >= 2 seeds; importing jaxrl_gen turns it off."""
    args = ["--env", "MultiRoom-N2-S4", "--torso", "minigrid", "--hidden", "[16]", "--num-envs", "4",
            "--num-steps", "8", "--total-steps", "32", "--num-seeds", "3", "--log-every", "1", "--num-eval-envs", "2",
            "--eval-steps", "4", "--out", str(tmp_path / "run"), "--no-progress"]
    try:
        r = _cli(*args, timeout=240)
    except subprocess.TimeoutExpired:
        pytest.fail("3-seed MultiRoom run hung (XLA CPU scheduler deadlock)")
    assert r.returncode == 0, r.stderr[-2000:]
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()]
    assert {row["run"] for row in rows} == {0, 1, 2}


_MANY_INITS = """
import jax
from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
from jaxrl_gen.algos.registry import config_for
cfg = config_for("ppo", {"env": "GridNav-5x5", "num_envs": 8, "num_steps": 8, "num_seeds": 32,
                         "total_steps": 64, "log_every": 1, "num_eval_envs": 2})
tr = Trainer(cfg)
for _ in range(3):
    jax.block_until_ready(tr.init(run_keys(cfg), batch_hparams(cfg)))
print("done")
"""


def test_initialising_many_runs_does_not_deadlock_the_cpu():
    """Regression: vmapping the network init over 32 runs made the orthogonal initialisers one
    batched LAPACK QR each, and two such QR kernels at once deadlocked XLA's CPU thread pool (3 of
    4 tries hung, with or without the scheduler flag); runs are now initialised one after another."""
    try:
        r = subprocess.run([sys.executable, "-c", _MANY_INITS], capture_output=True, text=True, timeout=180, cwd=ROOT)
    except subprocess.TimeoutExpired:
        pytest.fail("initialising 32 runs hung (batched QR deadlock)")
    assert r.returncode == 0 and "done" in r.stdout, r.stderr[-2000:]


def test_resume_with_actor_lag_restores_the_acting_params(tmp_path):
    """The ring of lagged acting params is checkpointed: an interrupted actor_lag run resumes to the
    uninterrupted run's numbers."""
    cfg = tiny(algo="impala", num_epochs=1, num_minibatches=1, actor_lag=2, total_steps=4 * 8 * 4)
    train_run(cfg, tmp_path / "full", progress=False)
    assert train_run(cfg, tmp_path / "part", progress=False, stop_after_chunks=1).interrupted
    train_run(cfg, tmp_path / "part", resume=True, progress=False)
    a, b = _rows(tmp_path / "full"), _rows(tmp_path / "part")
    assert len(a) == len(b) == 4 and any(r["loss/approx_kl"] > 1e-6 for r in a)
    for ra, rb in zip(a, b):
        assert {k: v for k, v in ra.items() if v is not None} == {k: v for k, v in rb.items() if v is not None}


def test_resume_with_larger_total_steps_extends_a_finished_run(tmp_path):
    """--resume DIR --total-steps N continues a finished constant-lr run to N steps, with the same
    metrics as a run started with N; a shrinking budget, a decaying schedule and any other option
    beside --resume exit 2 before compiling."""
    cfg = tiny(total_steps=4 * 8 * 4)
    long = train_run(cfg.replace(total_steps=4 * 8 * 8), tmp_path / "long", progress=False)
    assert not long.interrupted
    train_run(cfg, tmp_path / "short", progress=False)
    assert main(["--resume", str(tmp_path / "short"), "--total-steps", str(4 * 8 * 8), "--no-progress"]) == 0
    a, b = _rows(tmp_path / "long"), _rows(tmp_path / "short")
    assert len(a) == len(b) == 8
    for ra, rb in zip(a, b):
        assert {k: v for k, v in ra.items() if v is not None} == {k: v for k, v in rb.items() if v is not None}
    assert json.loads((tmp_path / "short" / "config.json").read_text())["config"]["total_steps"] == 4 * 8 * 8
    for extra in (["--total-steps", "32"], ["--lr", "0.1"]):
        assert main(["--resume", str(tmp_path / "short"), *extra]) == 2
    lin = cfg.replace(lr_schedule="linear")
    train_run(lin, tmp_path / "lin", progress=False)
    assert main(["--resume", str(tmp_path / "lin"), "--total-steps", str(4 * 8 * 8)]) == 2
    with pytest.raises(ConfigError, match="lr_schedule"):  # the Python entry point refuses it too
        train_run(lin.replace(total_steps=4 * 8 * 8), tmp_path / "lin", resume=True, progress=False)


def test_branch_trains_on_from_a_checkpoint_with_changed_traced_options(tmp_path, capsys):
    """--branch SRC --out DST: with no change it continues exactly as --resume of SRC does; with a traced option
    changed it shares SRC's rows up to the checkpoint, differs after, and records what changed; a static option,
    a missing --out, a used directory or a sweep exit 2 before anything is written."""
    cfg = tiny(total_steps=4 * 8 * 6)
    src = tmp_path / "src"
    assert train_run(cfg, src, progress=False, stop_after_chunks=1).interrupted  # checkpoint at update 2
    same, ent = tmp_path / "same", tmp_path / "ent"
    assert main(["--branch", str(src), "--out", str(same), "--no-progress"]) == 0
    assert main(["--branch", str(src), "--out", str(ent), "--ent-coef", "0.5", "--coefs", "int_lr=1e-5",
                 "--no-progress"]) == 0
    train_run(cfg, src, resume=True, progress=False)
    a, b, c = _rows(src), _rows(same), _rows(ent)
    assert len(a) == len(b) == len(c) == 6
    strip = lambda r: {k: v for k, v in r.items() if v is not None}
    assert [strip(r) for r in a] == [strip(r) for r in b]
    assert [strip(r) for r in a[:2]] == [strip(r) for r in c[:2]]
    assert all(ra["loss/entropy"] != rc["loss/entropy"] for ra, rc in zip(a[2:], c[2:]))
    stored = json.loads((ent / "config.json").read_text())
    assert stored["config"]["ent_coef"] == 0.5 and stored["config"]["out"] == str(ent)
    assert stored["branch"]["from"] == str(src) and stored["branch"]["update"] == 2
    assert stored["branch"]["changed"]["ent_coef"] == [cfg.ent_coef, 0.5]
    assert stored["branch"]["changed"]["coefs"][1]["int_lr"] == 1e-5
    capsys.readouterr()
    for extra, needle in ((["--out", str(tmp_path / "b"), "--num-envs", "8"], "--num-envs cannot change; a branch may change: --lr, --gamma"),
                          ([], "needs --out NEW_DIR"),
                          (["--out", str(ent)], "already holds a run"),
                          (["--out", str(tmp_path / "b"), "--resume", str(src)], "takes no --resume")):
        assert main(["--branch", str(src), *extra]) == 2
        assert needle in capsys.readouterr().err
    assert main(["--branch", str(tmp_path / "nope"), "--out", str(tmp_path / "b")]) == 2
    assert "no checkpoint to branch from" in capsys.readouterr().err
    (tmp_path / "sw").mkdir()
    (tmp_path / "sw" / "sweep.json").write_text("{}")
    assert main(["--branch", str(tmp_path / "sw"), "--out", str(tmp_path / "b")]) == 2
    assert "sweep.json" in capsys.readouterr().err and not (tmp_path / "b").exists()
