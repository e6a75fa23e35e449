"""Multi-device layouts on the CPU with 4 forced host devices (in a subprocess, since the device
count is fixed when JAX starts)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import tiny

from jaxrl_gen.config import ConfigError
from jaxrl_gen.launch import train_run
from jaxrl_gen.sharding import choose_layout

HERE = Path(__file__).resolve().parent
# the tests of the 4-device subprocess run on one xdist worker (--dist loadgroup), so it runs once
SHARED = pytest.mark.xdist_group("sharded")
KEYS = ("loss/value", "loss/policy", "loss/entropy", "train/reward", "eval_test/return", "eval_train/return")


@pytest.fixture(scope="module")
def sharded(tmp_path_factory):
    out = tmp_path_factory.mktemp("sharded")
    env = {**os.environ, "XLA_FLAGS": os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4",
           "PYTHONPATH": str(HERE) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, str(HERE / "sharded_worker.py"), str(out)], capture_output=True, text=True,
                       env=env, timeout=900, cwd=HERE)
    assert r.returncode == 0, r.stderr[-3000:]
    line = next(l for l in r.stdout.splitlines() if l.startswith("RESULT "))
    return out, json.loads(line[len("RESULT "):])


def _compare(a, b, rtol, atol):
    assert len(a) == len(b) and len(a) > 0
    for ra, rb in zip(a, b):
        assert (ra["update"], ra["seed"]) == (rb["update"], rb["seed"])
        for k in KEYS:
            if ra.get(k) is None:
                assert rb.get(k) is None, k
            else:
                np.testing.assert_allclose(ra[k], rb[k], rtol=rtol, atol=atol, err_msg=k)


@SHARED
def test_runs_split_across_devices_equal_one_device(sharded):
    _, res = sharded
    assert res["layout_runs"] == "runs"
    _compare(res["runs_1"], res["runs_4"], rtol=1e-5, atol=1e-6)


@SHARED
def test_data_parallel_matches_single_device(sharded):
    _, res = sharded
    assert res["layout_envs"] == "envs"
    _compare(res["envs_1"], res["envs_4"], rtol=2e-3, atol=1e-4)


@SHARED
def test_run_dir_written_on_4_devices_resumes_on_1(sharded):
    out, _ = sharded
    cfg = tiny(num_seeds=4, total_steps=4 * 8 * 6)
    s = train_run(cfg.replace(devices=1), out / "moved", resume=True, progress=False)
    assert not s.interrupted
    rows = [json.loads(l) for l in (out / "moved" / "metrics.jsonl").read_text().splitlines()]
    assert sorted({r["update"] for r in rows}) == list(range(6)) and len(rows) == 4 * 6
    ref = train_run(cfg.replace(devices=1), out / "ref", progress=False)
    ref_rows = [json.loads(l) for l in (ref.run_dir / "metrics.jsonl").read_text().splitlines()]
    _compare(ref_rows, rows, rtol=1e-5, atol=1e-6)


def test_layout_choice_and_errors():
    assert choose_layout("auto", 4, 8, 3) == "runs"
    assert choose_layout("auto", 4, 1, 16) == "envs"
    with pytest.raises(ConfigError, match="divide neither"):
        choose_layout("auto", 4, 3, 6)
    with pytest.raises(ConfigError, match="do not split evenly"):
        choose_layout("envs", 4, 4, 6)
