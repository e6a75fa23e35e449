"""The GPU study script's packing (`experiments/ride_study.sh __pack`): one tarball per task holding that task's
runs only, and, with checkpoints over the size a device file may come back with, one checkpoint tarball per run."""

import os
import shutil
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "experiments" / "ride_study.sh"


def _names(path: Path) -> set[str]:
    with tarfile.open(path) as t:
        return {m.name for m in t.getmembers() if m.isfile()}


def _empty_study(tmp_path: Path, name: str) -> Path:
    """A study folder already set up (its `src/` there: no install, no GPU monitor) with no runs yet."""
    study = tmp_path / name
    (study / "src").mkdir(parents=True)
    (study / "runs" / "logs").mkdir(parents=True)
    return study


def _study(tmp_path: Path, name: str) -> Path:
    study = _empty_study(tmp_path, name)
    (study / "gpu.txt").write_text("no GPU\n")  # what the set-up writes and a pack copies
    (study / "progress.log").write_text("")
    # task "A" has two runs; "A-big" is another task whose name starts with A's
    for run, size in (("A-ride", 3000), ("A-none", 3000), ("A-big-ride", 10)):
        _run(study, run, size)
    return study


def _run(study: Path, run: str, size: int = 10) -> None:
    (study / "runs" / run / "checkpoint").mkdir(parents=True)
    (study / "runs" / run / "metrics.jsonl").write_text('{"update": 0}\n')
    (study / "runs" / run / "checkpoint" / "state").write_bytes(os.urandom(size))


def _pack(tmp_path: Path, ckpt: int, limit: int, study: Path | None = None, final: bool = False,
          path: str | None = None, out_name: str | None = None) -> Path:
    study = study or _study(tmp_path, f"study{ckpt}")
    out = tmp_path / (out_name or f"out{ckpt}")
    out.mkdir(exist_ok=True)  # an existing one: the next pack into the same $OUT
    env = {**os.environ, "STUDY": str(study), "OUT": str(out), "CKPT": str(ckpt), "PACK_LIMIT": str(limit),
           "NO_WHEELS": "1", "PATH": path or os.environ["PATH"]}
    r = subprocess.run(["bash", str(SCRIPT), "__pack", *(["final"] if final else [])], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    return out


@pytest.mark.skipif(shutil.which("tar") is None, reason="needs tar")
def test_pack_keeps_tasks_apart_and_splits_checkpoints_over_the_limit(tmp_path):
    out = _pack(tmp_path, ckpt=1, limit=2000)
    # A's runs with checkpoints come to over the limit: its tarball has the metrics, each run's checkpoint its own
    assert _names(out / "runs_A.tgz") == {"A-ride/metrics.jsonl", "A-none/metrics.jsonl"}
    assert _names(out / "runs_A-ride.ckpt.tgz") == {"A-ride/checkpoint/state"}
    assert _names(out / "runs_A-none.ckpt.tgz") == {"A-none/checkpoint/state"}
    # the small task keeps its checkpoint in its one tarball
    assert _names(out / "runs_A-big.tgz") == {"A-big-ride/metrics.jsonl", "A-big-ride/checkpoint/state"}
    assert {p.name for p in out.iterdir()} == {"gpu.txt", "logs.tgz", "runs_A.tgz", "runs_A-big.tgz",
                                               "runs_A-ride.ckpt.tgz", "runs_A-none.ckpt.tgz"}

    out0 = _pack(tmp_path, ckpt=0, limit=2000)  # without CKPT: metrics only, whatever the size
    assert _names(out0 / "runs_A.tgz") == {"A-ride/metrics.jsonl", "A-none/metrics.jsonl"}
    assert not list(out0.glob("*.ckpt.tgz"))


@pytest.mark.skipif(shutil.which("tar") is None or shutil.which("split") is None, reason="needs tar and split")
def test_a_metrics_tarball_over_the_limit_comes_back_in_parts_that_join_to_it(tmp_path):
    study = _study(tmp_path, "study")
    (study / "runs" / "A-ride" / "metrics.jsonl").write_bytes(os.urandom(5000))  # incompressible: > 2 x 2000
    out = _pack(tmp_path, ckpt=0, limit=2000, study=study, out_name="o1")
    parts = sorted(p for p in out.iterdir() if p.name.startswith("runs_A.tgz."))
    assert [p.name for p in parts] == [f"runs_A.tgz.{i:02d}" for i in range(len(parts))] and len(parts) >= 3
    assert all(p.stat().st_size <= 2000 for p in parts)
    assert not (out / "runs_A.tgz").exists() and not list(out.glob(".*"))
    joined = tmp_path / "joined.tgz"
    joined.write_bytes(b"".join(p.read_bytes() for p in parts))
    assert _names(joined) == {"A-ride/metrics.jsonl", "A-none/metrics.jsonl"}
    assert (out / "runs_A-big.tgz").exists()  # the small task stays one file
    # the next pack into the same folder, once the run is small again, leaves no stale part behind
    (study / "runs" / "A-ride" / "metrics.jsonl").write_text('{"update": 0}\n')
    _pack(tmp_path, ckpt=0, limit=2000, study=study, out_name="o1")
    assert not list(out.glob("runs_A.tgz.*")) and _names(out / "runs_A.tgz") == {"A-ride/metrics.jsonl",
                                                                              "A-none/metrics.jsonl"}


@pytest.mark.skipif(shutil.which("pgrep") is None or shutil.which("setsid") is None, reason="needs pgrep and setsid")
def test_the_launcher_starts_the_next_spec_only_once_the_last_has_ended(tmp_path):
    # programs side by side on one GPU made 0.55x the frames of one alone, so by default they run in turn
    study = _empty_study(tmp_path, "study")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    log = tmp_path / "starts.log"
    # a stand-in for `python3 -m jaxrl_gen.run ... --out DIR`: notes when it starts and ends, trains for 3 s
    (bin_dir / "python3").write_text(f'#!/bin/sh\necho "start $(date +%s.%N)" >> {log}\nsleep 3\n'
                                     f'echo "end $(date +%s.%N)" >> {log}\n')
    (bin_dir / "python3").chmod(0o755)
    env = {**os.environ, "STUDY": str(study), "NO_WHEELS": "1", "PATH": f"{bin_dir}:{os.environ['PATH']}"}
    env.pop("MAX_RUNNING", None)
    subprocess.run(["bash", str(SCRIPT), "__launch", "a/T1.toml:ride", "a/T2.toml:ride"], cwd=tmp_path, env=env,
                   check=True, timeout=60)
    deadline = time.time() + 30
    while log.read_text().count("end") < 2 and time.time() < deadline:
        time.sleep(0.5)
    events = [line.split() for line in log.read_text().splitlines()]
    assert [e[0] for e in events] == ["start", "end", "start", "end"]
    assert float(events[2][1]) >= float(events[1][1])


@pytest.mark.skipif(shutil.which("tar") is None or shutil.which("pgrep") is None, reason="needs tar and pgrep")
def test_final_pack_leaves_out_delivered_tasks_until_their_runs_change(tmp_path):
    study = _study(tmp_path, "study")
    _pack(tmp_path, ckpt=0, limit=10**9, study=study, out_name="o1")  # a periodic pack marks nothing
    assert {p.name for p in _pack(tmp_path, 0, 10**9, study, final=True, out_name="o2").iterdir()} == {
        "gpu.txt", "logs.tgz", "runs_A.tgz", "runs_A-big.tgz"}
    # both tasks came back with no run going: the next call brings back only what changed
    assert {p.name for p in _pack(tmp_path, 0, 10**9, study, out_name="o3").iterdir()} == {"gpu.txt", "logs.tgz"}
    _run(study, "A-count")  # a queued run of task A started: A comes back again, with all three runs
    out = _pack(tmp_path, 0, 10**9, study, out_name="o4")
    assert {p.name for p in out.iterdir()} == {"gpu.txt", "logs.tgz", "runs_A.tgz"}
    assert _names(out / "runs_A.tgz") == {f"A-{m}/metrics.jsonl" for m in ("ride", "none", "count")}


@pytest.mark.skipif(shutil.which("tar") is None or shutil.which("pgrep") is None, reason="needs tar and pgrep")
def test_a_run_named_with_a_plus_counts_as_going_while_it_trains(tmp_path):
    # "ride+icm" has a regex metacharacter: the run must still be seen training, so a final pack marks nothing
    study = _study(tmp_path, "study")
    _run(study, "A-ride+icm")
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)", "jaxrl_gen.run", "--out",
                             str(study / "runs" / "A-ride+icm")])
    try:
        _pack(tmp_path, 0, 10**9, study, final=True, out_name="o1")
        out = _pack(tmp_path, 0, 10**9, study, out_name="o2")
    finally:
        proc.kill()
        proc.wait()
    assert {p.name for p in out.iterdir()} == {"gpu.txt", "logs.tgz", "runs_A.tgz"}
    assert "A-ride+icm/metrics.jsonl" in _names(out / "runs_A.tgz")


def _failing(bin_dir: Path, tool: str, status: int) -> str:
    """A PATH whose TOOL does its work, then exits with STATUS (a file that grew while read, a disk that filled up
    midway); a real failure of the tool keeps its own status."""
    bin_dir.mkdir(exist_ok=True)
    (bin_dir / tool).write_text(f'#!/bin/sh\n{shutil.which(tool)} "$@" || exit $?\nexit {status}\n')
    (bin_dir / tool).chmod(0o755)
    return f"{bin_dir}:{os.environ['PATH']}"


@pytest.mark.skipif(shutil.which("tar") is None, reason="needs tar")
def test_pack_keeps_an_archive_when_tar_says_a_file_changed(tmp_path):
    # GNU tar exits 1 when a file grew while it was read (a run appending to metrics.jsonl); the archive is whole
    out = _pack(tmp_path, ckpt=0, limit=10**9, path=_failing(tmp_path / "bin", "tar", 1))
    assert {p.name for p in out.iterdir()} == {"gpu.txt", "logs.tgz", "runs_A.tgz", "runs_A-big.tgz"}
    assert _names(out / "runs_A.tgz") == {"A-ride/metrics.jsonl", "A-none/metrics.jsonl"}


@pytest.mark.skipif(shutil.which("tar") is None or shutil.which("split") is None, reason="needs tar and split")
def test_a_failed_tar_or_split_leaves_no_temporary_file_and_keeps_the_last_good_archive(tmp_path):
    study = _study(tmp_path, "study")
    out = _pack(tmp_path, ckpt=0, limit=10**9, study=study)
    good = (out / "runs_A.tgz").read_bytes()
    _run(study, "A-icm")  # a new run, so a new archive would differ from the good one
    _pack(tmp_path, ckpt=0, limit=10**9, study=study, path=_failing(tmp_path / "bin_tar", "tar", 2))
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert (out / "runs_A.tgz").read_bytes() == good  # tar's status 2: the archive it wrote is not trusted
    # split writes its parts, then fails: no part comes back, the whole archive stays
    out2 = _pack(tmp_path, ckpt=0, limit=50, study=study, out_name="out_split",
                 path=_failing(tmp_path / "bin_split", "split", 1))
    assert not [p.name for p in out2.iterdir() if p.name.startswith(".") or p.name.startswith("runs_A.tgz.")]
    assert _names(out2 / "runs_A.tgz") == {"A-ride/metrics.jsonl", "A-none/metrics.jsonl", "A-icm/metrics.jsonl"}


ASIDE = SCRIPT.with_name("results_aside.sh")


def _git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_results_aside_moves_committed_results_out_and_back(tmp_path):
    repo = tmp_path / "repo"
    (repo / "experiments" / "results" / "run").mkdir(parents=True)
    (repo / "experiments" / "results" / "run" / "metrics.jsonl").write_text('{"update": 0}\n')
    (repo / "src.py").write_text("x = 1\n")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "init")
    aside = tmp_path / "aside"
    env = {**os.environ, "ASIDE": str(aside)}
    sh = lambda verb: subprocess.run(["bash", str(ASIDE), verb], cwd=repo, env=env, capture_output=True, text=True)
    # uncommitted results are not moved
    (repo / "experiments" / "results" / "new.md").write_text("new\n")
    r = sh("hide")
    assert r.returncode == 1 and "uncommitted" in r.stderr and (repo / "experiments" / "results").is_dir()
    (repo / "experiments" / "results" / "new.md").unlink()
    assert sh("hide").returncode == 0
    assert not (repo / "experiments" / "results").exists() and (aside / "run" / "metrics.jsonl").exists()
    assert sh("restore").returncode == 0
    assert (repo / "experiments" / "results" / "run" / "metrics.jsonl").exists() and not aside.exists()
    assert _git(repo, "status", "--porcelain") == ""
    # an aside copy lost with the session: restore checks the committed results out again
    assert sh("hide").returncode == 0
    shutil.rmtree(aside)
    assert sh("restore").returncode == 0 and _git(repo, "status", "--porcelain") == ""
    assert sh("bogus").returncode == 2
