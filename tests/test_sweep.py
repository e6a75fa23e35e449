"""Sweeps: one compile for settings x seeds, equal to single runs; memory planning; bad specs; report."""

import json
from pathlib import Path

import jax
import numpy as np
import pytest
from conftest import tiny

from jaxrl_gen import report, sweep
from jaxrl_gen.algos.core import Trainer
from jaxrl_gen.config import ConfigError
from jaxrl_gen.launch import train_run
from jaxrl_gen.run import main


def _rows(d):
    return [json.loads(l) for l in (Path(d) / "metrics.jsonl").read_text().splitlines()]


def test_grid_sweep_compiles_once_and_matches_single_runs(tmp_path, monkeypatch):
    cfg = tiny(num_seeds=2)
    dims = sweep.parse_cli(["lr=1e-3,1e-2", "ent_coef=0,0.05"])
    traced = []
    original = Trainer._chunk

    def counting(self, state, hp, start):
        traced.append(int(jax.tree_util.tree_leaves(hp)[0].shape[0]))
        return original(self, state, hp, start)

    monkeypatch.setattr(Trainer, "_chunk", counting)
    res = sweep.run_sweep(cfg, dims, None, tmp_path / "sw", max_memory=2**40, progress=False)
    monkeypatch.setattr(Trainer, "_chunk", original)
    assert len(res["settings"]) == 4 and len(res["parts"]) == 1
    # the memory planner's 1-run probe, then one program for all 4 settings x 2 seeds
    assert traced == [1, 8], traced
    rows = _rows(tmp_path / "sw" / "part-000")
    assert {(r["setting"], r["seed"]) for r in rows} == {(s, sd) for s in range(4) for sd in (0, 1)}
    # setting 3 (lr=1e-2, ent_coef=0.05) alone, as an ordinary run, gives the same metrics
    single = train_run(cfg.replace(lr=1e-2, ent_coef=0.05), tmp_path / "single", progress=False)
    ref = {(r["update"], r["seed"]): r for r in _rows(single.run_dir)}
    for r in (r for r in rows if r["setting"] == 3):
        s = ref[(r["update"], r["seed"])]
        for k in ("loss/value", "loss/policy", "train/reward", "eval_test/return"):
            if s.get(k) is not None:
                np.testing.assert_allclose(r[k], s[k], rtol=1e-4, atol=1e-5, err_msg=k)


def test_memory_planner_splits_and_resume_skips_finished_parts(tmp_path):
    cfg = tiny(num_seeds=1, total_steps=4 * 8 * 2)
    per_run = sweep.program_bytes(cfg, 1)
    assert per_run > 0
    dims = sweep.parse_cli(["lr=1e-3,2e-3,3e-3"])
    res = sweep.run_sweep(cfg, dims, None, tmp_path / "sw", max_memory=int(per_run * 2.5), progress=False)
    parts = res["parts"]
    assert len(parts) == 2 and [p["runs"] for p in parts] == [[0, 2], [2, 3]]
    # the second program is padded to the first one's size; the pad writes no rows
    rows = _rows(tmp_path / "sw" / "part-001")
    assert {r["setting"] for r in rows} == {2} and len(rows) == cfg.num_updates
    before = (tmp_path / "sw" / "part-000" / "metrics.jsonl").read_text()
    again = sweep.run_sweep(cfg, [], None, tmp_path / "sw", resume=True, progress=False)
    assert not again["interrupted"]
    assert (tmp_path / "sw" / "part-000" / "metrics.jsonl").read_text() == before


def test_static_keys_split_into_programs():
    cfg = tiny()
    settings = sweep.expand(sweep.parse_cli(["lr=1e-3,1e-2", "num_epochs=1,2"]), None)
    groups = sweep.group(cfg, settings)
    assert len(settings) == 4 and len(groups) == 2
    assert sorted(g.cfg.num_epochs for g in groups) == [1, 2]


def test_random_search_draws_within_bounds():
    dims = sweep.parse_cli(["lr=loguniform(1e-5,1e-2)", "num_epochs=choice(1,3)", "ent_coef=0,0.01"])
    settings = sweep.expand(dims, 5, seed=3)
    assert len(settings) == 10
    assert all(1e-5 <= s["lr"] <= 1e-2 and s["num_epochs"] in (1, 3) for s in settings)
    assert settings == sweep.expand(dims, 5, seed=3)


@pytest.mark.parametrize("spec, needle", [
    (["lrr=1e-3,1e-2"], "Did you mean 'lr'"),
    (["lr=fast,1e-2"], "cannot read 'fast' as float"),
    (["num_seeds=1,2"], "cannot be swept"),
    (["lr=gaussian(0,1)"], "unknown distribution 'gaussian'"),
    (["num_envs=uniform(4,8)"], "needs a real-valued key"),
    (["lr=loguniform(1e-4,1e-2)"], "need --sweep-samples"),
    (["num_minibatches=3,4"], "not divisible by num_minibatches=3"),
    (["lr"], "must look like KEY=V1,V2"),
    (["target_kl=0,-0.1"], "'target_kl' must be >= 0"),
    (["adv_std_decay=0,1.5"], "'adv_std_decay' must be in [0, 1)"),
])
def test_bad_sweep_specs_exit_2_before_compiling(spec, needle, capsys, monkeypatch):
    monkeypatch.setattr(Trainer, "__init__", lambda *a, **k: pytest.fail("must fail before building"))
    assert main(["--sweep", *spec]) == 2
    assert needle in capsys.readouterr().err


def test_sweep_table_in_config_file(tmp_path):
    from jaxrl_gen.run import resolve

    f = tmp_path / "s.toml"
    f.write_text('num_seeds = 2\n[sweep]\nlr = [1e-3, 3e-3]\nent_coef = {dist = "uniform", low = 0.0, high = 0.1}\nsamples = 3\n')
    cfg, args = resolve(["--config", str(f)])
    assert cfg.num_seeds == 2 and args.sweep_samples == 3
    assert len(sweep.expand(args.sweep_dims, args.sweep_samples)) == 6
    f.write_text("[sweep]\nlearning_rate = [1e-3]\n")
    with pytest.raises(ConfigError, match="unknown sweep key 'learning_rate'"):
        resolve(["--config", str(f)])


def test_report_writes_table_plots_normalised_scores_and_best(tmp_path, capsys):
    cfg = tiny(num_seeds=2)
    sweep.run_sweep(cfg, sweep.parse_cli(["lr=1e-3,1e-2"]), None, tmp_path / "sw", max_memory=2**40, progress=False)
    train_run(cfg, tmp_path / "base", progress=False)
    assert report.main([str(tmp_path / "sw"), "--baseline", str(tmp_path / "base"), "--reps", "200"]) == 0
    md = (tmp_path / "sw" / "report.md").read_text()
    assert "IQM [95% CI]" in md and "lr=0.001" in md and "lr=0.01" in md and "normalised by the baseline" in md
    assert "Best setting" in md and "best setting:" in capsys.readouterr().out
    for name in ("curves.png", "final_scores.png"):
        assert (tmp_path / "sw" / name).stat().st_size > 1000
    assert report.main([str(tmp_path / "sw"), "--metric", "nope"]) == 2


def test_aggregate_matches_numpy_on_known_scores():
    agg = report.aggregate({"a": {"t": [1.0, 2.0, 3.0, 4.0, 100.0]}}, reps=100)["a"]
    # rliable's median is over tasks of the per-task mean (a single task: the mean)
    assert agg["mean"] == pytest.approx(22.0) and agg["median"] == pytest.approx(22.0)
    three = report.aggregate({"a": {"t1": [1.0, 3.0], "t2": [10.0, 10.0], "t3": [0.0, 1.0]}}, reps=50)["a"]
    assert three["median"] == pytest.approx(2.0) and three["mean"] == pytest.approx(25 / 6)
    # IQM of 5 values trims 25% at each end (scipy trim_mean): mean of the middle 2.5 -> (2*0.75+3+4*0.75)/2.5
    assert agg["iqm"] == pytest.approx((2 * 0.75 + 3 + 4 * 0.75) / 2.5)
    assert agg["iqm_lo"] <= agg["iqm"] <= agg["iqm_hi"]
