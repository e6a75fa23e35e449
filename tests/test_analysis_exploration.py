"""The exploration analysis on a real (tiny) RIDE run made by the CLI: files written, the
per-action table equal to a direct NumPy computation from the returned arrays, steps after an
episode's end excluded, and the learning-curves entry point."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxrl_gen.algos.exploration import ACTION_NAMES
from jaxrl_gen.analysis import curves as C
from jaxrl_gen.analysis import exploration as A
from jaxrl_gen.analysis import figures as F
from jaxrl_gen.run import main as run_main

# level 2 of MultiRoom-N2-S4: the goal is two cells from the start, so a near-random policy reaches
# it within the 40 steps in some episodes, which end early and leave masked steps behind
LEVEL, EPISODES = 2, 32


def _train(out):
    # 2 updates of 4 envs x 24 steps: every env finishes an episode (40 steps), so the training
    # metrics (train/success, ride/distinct_states) have values at the second update
    args = ["--env", "MultiRoom-N2-S4", "--torso", "minigrid", "--hidden", "[16]", "--num-envs", "4",
            "--num-steps", "24", "--total-steps", str(4 * 24 * 2), "--log-every", "2", "--num-epochs", "1",
            "--num-minibatches", "1", "--num-eval-envs", "2", "--eval-steps", "4", "--bonus", "ride",
            "--int-coef", "0.1", "--num-seeds", "2", "--out", str(out), "--no-progress"]
    assert run_main(args) == 0
    return out


def test_analysis_of_a_tiny_ride_run(tmp_path):
    """One test (so that pytest-xdist trains the run once): train, analyse, check, plot curves."""
    run_dir = _train(tmp_path / "run")
    out = tmp_path / "analysis"
    res = A.analyse(run_dir, run=0, level=LEVEL, episodes=EPISODES, out=out, seed=0)
    _check_files_and_summary(res, out)
    _check_per_action_means_match_numpy(res, out)
    _check_steps_after_the_episode_end_are_masked(res, out)
    _check_curves_entry_point(run_dir, tmp_path / "curves")
    _check_rooms_reached(res)
    _check_a_checkpoint_without_a_newer_field_loads(run_dir, tmp_path / "old")
    _check_all_runs_share_one_player(run_dir, res, tmp_path / "all")


def _check_files_and_summary(res, out):
    for name in ("per_action.md", "per_action.json", "reward_heatmap.png", "visits_heatmap.png", "summary.json"):
        assert (out / name).stat().st_size > 200, name
    s = json.loads((out / "summary.json").read_text())
    a = res["arrays"]
    assert s["episodes"] == EPISODES and s["level"] == LEVEL and s["bonus"] == "ride"
    assert s["success_rate"] == pytest.approx(a["success"].mean())
    assert s["mean_length"] == pytest.approx(a["length"].mean())
    # distinct full states: at least the first one, at most one per step plus the first
    assert np.all(a["distinct_states"] >= 1) and np.all(a["distinct_states"] <= a["length"] + 1)
    assert a["visits"].sum() == a["length"].sum() + EPISODES
    md = (out / "per_action.md").read_text()
    assert all(f"| {name} |" in md for name in ACTION_NAMES)


def _check_per_action_means_match_numpy(res, out):
    a = res["arrays"]
    live, act, r = a["live"], a["action"], a["int_reward"]
    table = json.loads((out / "per_action.json").read_text())
    for i, name in enumerate(ACTION_NAMES):
        m = live & (act == i)
        row = table["actions"][name]
        assert row["steps"] == int(m.sum())
        if m.any():
            assert row["mean"] == pytest.approx(float(r[m].mean()), rel=1e-6, abs=1e-12)
            assert row["std_steps"] == pytest.approx(float(r[m].std()), rel=1e-5, abs=1e-12)
        else:
            assert row["mean"] is None
    turns = live & np.isin(act, [0, 1])
    assert table["groups"]["turn left/right"]["mean"] == pytest.approx(float(r[turns].mean()), rel=1e-6)
    assert table["groups"]["all steps"]["mean"] == pytest.approx(float(r[live].mean()), rel=1e-6)
    assert np.all(r[live] >= 0) and np.isfinite(r[live]).all()


def _check_steps_after_the_episode_end_are_masked(res, out):
    a = res["arrays"]
    T = a["live"].shape[0]
    t = np.arange(T)[:, None]
    assert T == 40
    assert np.array_equal(a["live"], t < a["length"][None, :])  # live up to and including the last step
    assert np.all(a["done"].sum(0) == 1)  # every episode ends exactly once within max_steps
    early = a["length"] < T
    assert early.any() and np.all(a["success"][early])  # some episodes reached the goal early
    assert np.isnan(a["int_reward"][~a["live"]]).all()
    table = json.loads((out / "per_action.json").read_text())
    steps = sum(row["steps"] for row in table["actions"].values())
    assert steps == a["length"].sum() < T * EPISODES


def _check_curves_entry_point(ride_run, tmp_path):
    assert A.main(["curves", str(ride_run), "--out", str(tmp_path), "--metric", "train/success"]) == 0
    assert (tmp_path / "curves.png").stat().st_size > 1000
    data = json.loads((tmp_path / "curves.json").read_text())
    (run,) = data["runs"]
    assert run["label"] == "ride (ppo)"
    rows = [json.loads(line) for line in (ride_run / "metrics.jsonl").read_text().splitlines()]
    # mean over the two seeds at each logged frame count
    by_step = {}
    for r in rows:
        if r.get("ride/distinct_states") is not None:
            by_step.setdefault(r["env_steps"], []).append(r["ride/distinct_states"])
    want = [np.mean(v) for _, v in sorted(by_step.items())]
    assert want and run["distinct_states"]["0"]["mean"] == pytest.approx(want)
    assert run["metric"]["0"]["x"] == sorted({r["env_steps"] for r in rows if r.get("train/success") is not None})


def _check_rooms_reached(res):
    """N2-S4 has two rooms and one door: an episode counts 2 exactly when it occupied the door cell
    (the only way into room 2), and every episode that reached the goal counts 2."""
    import jax
    import jax.numpy as jnp

    from jaxrl_gen.envs import registry
    from jaxrl_gen.envs.minigrid import engine as E

    env, params = registry.make("MultiRoom-N2-S4")
    grid = np.asarray(jax.device_get(env.reset_to_level(jnp.int32(LEVEL), params)[1].grid))
    (door,) = np.argwhere((grid & 15) == E.DOOR)
    a, s = res["arrays"], res["summary"]
    assert s["rooms_in_level"] == 2
    for e in range(a["live"].shape[1]):
        cells = np.concatenate([a["pos"][:1, e], a["next_pos"][:, e][a["live"][:, e]]])
        on_door = bool(np.all(cells == door, axis=1).any())
        assert a["rooms_reached"][e] == (2 if on_door else 1), e
    assert np.all(a["rooms_reached"][a["success"]] == 2) and (a["rooms_reached"] == 1).any()
    assert s["mean_rooms_reached"] == pytest.approx(a["rooms_reached"].mean())
    assert sum(s["rooms_reached_episodes"].values()) == EPISODES


def _check_a_checkpoint_without_a_newer_field_loads(run_dir, old):
    """A checkpoint written before TrainState gained a field (here adv_var) still loads for analysis,
    the field as init writes it and everything else as saved."""
    import shutil

    import jax
    from flax import serialization

    shutil.copytree(run_dir, old)
    path = old / "checkpoint" / "state.msgpack"
    saved = serialization.msgpack_restore(path.read_bytes())
    del saved["adv_var"]
    path.write_bytes(serialization.msgpack_serialize(saved))
    _, state, _ = A.load_run(old, 0)
    _, fresh, _ = A.load_run(run_dir, 0)
    assert float(state.adv_var) == 0.0
    for x, y in zip(jax.tree_util.tree_leaves(state.params), jax.tree_util.tree_leaves(fresh.params), strict=True):
        assert np.array_equal(np.asarray(x), np.asarray(y))


def _check_all_runs_share_one_player(run_dir, res, out):
    """``--run all``: run 0 plays exactly as alone, run 1 is its own seed, the table's mean is theirs,
    and a run index out of range or not a number is a clear error before anything is played."""
    many = A.analyse_runs(run_dir, None, level=LEVEL, episodes=EPISODES, out=out, seed=0)
    one, two = (r["summary"] for r in many["results"])
    assert one == res["summary"] and two["run"] == 1 and two["seed"] == one["seed"] + 1
    for k in ("action", "pos", "live"):
        assert np.array_equal(many["results"][0]["arrays"][k], res["arrays"][k]), k
    assert not np.array_equal(many["results"][1]["arrays"]["action"], res["arrays"]["action"])
    table = json.loads((out / "runs.json").read_text())
    assert [row["run"] for row in table["runs"]] == [0, 1]
    assert table["mean_std"]["success_rate"]["mean"] == pytest.approx((one["success_rate"] + two["success_rate"]) / 2)
    assert (out / "run1" / "visits_heatmap.png").exists() and "| mean +- std |" in (out / "runs.md").read_text()
    assert A.main([str(run_dir), "--run", "0,2"]) == 2
    assert A.main([str(run_dir), "--run", "first"]) == 2


def test_door_depth_counts_the_doors_crossed():
    """A 7x5 grid split by a wall at x = 3 with a door at (3, 2): the start side is 0, the door and
    the far side 1, walls -1; a sealed cell stays -1."""
    from jaxrl_gen.envs.minigrid import engine as E

    g = np.full((7, 5), E.EMPTY, np.int32)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = E.WALL_CODE
    g[3, :] = E.WALL_CODE
    g[3, 2] = E.door(0, E.CLOSED)
    d = F.door_depth(g, (1, 2))
    assert d[1, 1] == d[2, 3] == 0 and d[3, 2] == 1 and d[4, 1] == d[5, 3] == 1
    assert d[0, 0] == d[3, 1] == -1
    g[5, 1:4] = E.WALL_CODE
    g[4, 1:4] = E.WALL_CODE
    assert F.door_depth(g, (1, 2))[5, 2] == -1
    rec = {"live": np.array([[True, True], [True, False]]), "pos": np.array([[[1, 2], [2, 2]], [[2, 2], [3, 2]]]),
           "next_pos": np.array([[[2, 2], [3, 2]], [[3, 2], [4, 2]]])}
    assert F.rooms_reached(d, rec).tolist() == [2, 2]


def test_bad_run_dir_exits_2(tmp_path):
    assert A.main([str(tmp_path / "missing")]) == 2
    assert A.main(["curves", str(tmp_path / "missing"), "--out", str(tmp_path)]) == 2


def test_bad_play_options_are_refused_before_the_run_is_loaded(tmp_path):
    """The run directory does not exist: the options' error must come first, naming the valid choices."""
    with pytest.raises(ValueError, match="--attribute 'at': one of from, to"):
        A.analyse(tmp_path / "missing", attribute="at")
    with pytest.raises(ValueError, match="--episodes 0: at least 1"):
        A.analyse_runs(tmp_path / "missing", episodes=0)
    assert A.PlayOptions(level=3).episodes == 100


def test_finished_episodes_leave_the_count_tables_alone():
    """A masked (finished) env neither changes its episode table nor adds to the shared lifetime
    table: the result equals visiting the live envs' keys only."""
    import jax
    import jax.numpy as jnp

    from jaxrl_gen.algos import exploration as X
    from jaxrl_gen.algos.plugins import Transition
    from jaxrl_gen.envs import registry

    env, params = registry.make("MultiRoom-N2-S4")
    m = X.ExplorationBonus("count", env, params, count_table_bits=8)
    obs, s0 = jax.vmap(env.reset_to_level, in_axes=(0, None))(jnp.arange(3), params)
    ep = m.init_episodic(3, obs, s0)
    ep = {**ep, "lifetime": {**ep["lifetime"], "counts": ep["lifetime"]["counts"].at[5].set(7)}}
    live = jnp.array([True, False, True])
    tr = Transition(obs, jnp.zeros(3, jnp.int32), obs, jnp.zeros(3, bool), obs, s0, s0)
    new, _ = m.on_step({}, ep, tr)
    kept = A._keep_finished(m, new, ep, live, tr)
    keys = m.key_fn(s0, obs)
    want, _, _ = X.global_visit(ep["lifetime"], keys[np.array([0, 2])])
    assert np.array_equal(kept["lifetime"]["counts"], want["counts"])
    assert int(kept["visits"]["size"][1]) == 0 and np.asarray(kept["visits"]["size"])[[0, 2]].tolist() == [1, 1]


def test_frames_to_threshold_per_seed_on_known_rows():
    """First env_steps where each seed's smoothed metric reaches the threshold, None when never."""
    vals = {0: [0.0, 0.5, 1.0, 1.0], 1: [0.0, 0.0, 0.0, 0.2], 2: [1.0, 0.0, 1.0, 1.0]}
    rows = [{"env_steps": 100 * (i + 1), "run": r, "setting": 0, "m": v}
            for r, vs in vals.items() for i, v in enumerate(vs)]
    rows.append({"env_steps": 500, "run": 0, "setting": 0, "m": None})  # unlogged values are skipped
    (t,) = C.frames_to(rows, "m", 0.9).values()
    assert t["frames"] == {0: 300, 1: None, 2: 100} and t["reached"] == 2 and t["runs"] == 3
    assert t["final"] == {0: 1.0, 1: 0.2, 2: 1.0}
    # run 2 reaches 0.9 at once, falls to 0 and recovers: its lowest after reaching is that 0
    assert t["lowest"] == {0: (1.0, 300), 1: None, 2: (0.0, 200)}
    # means of the last 2 logs (the first log alone): run 0 -> 0 .25 .75 1, run 2 -> 1 .5 .5 1
    (t2,) = C.frames_to(rows, "m", 0.7, smooth=2).values()
    assert t2["frames"] == {0: 300, 1: None, 2: 100}
    (t3,) = C.frames_to(rows, "m", 0.8, smooth=2).values()
    assert t3["frames"] == {0: 400, 1: None, 2: 100}


def test_run_summary_counts_goal_reaches_windows_distinct_states_and_last_evals():
    """Successes are success x episodes per log, binned by frames; distinct states are
    episode-weighted means per sixth of the frames; the last logged evaluation per seed is kept."""
    nan = float("nan")
    rows = [  # 600 frames, 2 seeds; log i at env_steps 100 * (i + 1)
        {"env_steps": 100, "run": 0, "train/success": 0.5, "train/episodes": 4, "ride/distinct_states": 10.0},
        {"env_steps": 100, "run": 1, "train/success": nan, "train/episodes": 0, "ride/distinct_states": nan},
        {"env_steps": 200, "run": 0, "train/success": 0.0, "train/episodes": 2, "ride/distinct_states": 30.0,
         "eval_train/success": 0.25, "eval_test/success": 0.0},
        {"env_steps": 400, "run": 1, "train/success": 1.0, "train/episodes": 3, "ride/distinct_states": 20.0},
        {"env_steps": 600, "run": 0, "train/success": 0.25, "train/episodes": 4, "ride/distinct_states": 40.0,
         "eval_train/success": 0.5, "eval_test/success": 0.75},
        {"env_steps": 600, "run": 1, "train/success": 0.0, "train/episodes": 4, "ride/distinct_states": 60.0},
    ]
    s = C.run_summary(rows, windows=3)
    assert s["frames_per_seed"] == 600 and s["seeds"] == 2 and s["episodes"] == 17
    assert s["successes"] == 6 and s["per_window"] == [2, 3, 1] and s["per_seed"] == [3, 3]
    # sixth 1 (frames 1-100): 10; sixth 4 (301-400): 20; sixth 6 (501-600): (40*4 + 60*4) / 8 = 50
    assert s["distinct_states"] == [10.0, 20.0, 50.0]
    assert s["last_eval"] == [[0.5, 0.75], [None, None]]
    # a common span of 300 frames: the rows past it are dropped, the windows are 100 frames each
    c = C.run_summary(rows, windows=3, frames=300)
    assert c["frames_per_seed"] == 200 and c["per_window"] == [2, 0, 0] and c["episodes"] == 6
    assert c["distinct_states"] == [None, 30.0, None]  # sixths of 300: 1-50, 151-200, 251-300
    with pytest.raises(ValueError, match="no metrics"):
        C.run_summary([])
    with pytest.raises(ValueError, match="at or before 50 frames"):
        C.run_summary(rows, frames=50)


def test_summary_metrics_columns_are_sixth_means_and_bonus_names_each_runs_own_prefix(tmp_path, capsys):
    """``--metrics``: the plain mean of each key's logged values per sixth (1, 4, 6) over all seeds;
    ``bonus/KEY`` reads the run's own bonus prefix; a key no run logged is an error naming the keys."""
    nan = float("nan")
    rows = [{"env_steps": 100 * (i + 1), "run": r, "ride/reward": v, "loss/entropy": 1.0 + i}
            for i, vals in enumerate([(0.1, 0.3), (5.0, 5.0), (9.0, 9.0), (0.2, nan), (7.0, 7.0), (0.4, 0.6)])
            for r, v in enumerate(vals)]
    m = C.sixth_means(rows, ["ride/reward", "loss/entropy", "absent"])
    assert np.allclose(m["ride/reward"], [0.2, 0.2, 0.5]) and m["loss/entropy"] == [1.0, 4.0, 6.0]
    assert m["absent"] == [None, None, None]
    # a span of 300: sixths 1-50 (no log), 151-200, 251-300
    assert C.sixth_means(rows, ["ride/reward"], frames=300)["ride/reward"] == [None, 5.0, 9.0]
    for name, bonus in (("a", "ride"), ("b", "none")):
        (tmp_path / name).mkdir()
        (tmp_path / name / "config.json").write_text(json.dumps({"config": {"bonus": bonus}}))
        (tmp_path / name / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    dirs = [str(tmp_path / "a"), str(tmp_path / "b")]
    assert A.main(["summary", *dirs, "--metrics", "bonus/reward", "loss/entropy"]) == 0
    head, _, a, b = capsys.readouterr().out.splitlines()
    assert head.endswith("| bonus/reward, sixths 1 / 4 / 6 | loss/entropy, sixths 1 / 4 / 6 |")
    assert a.endswith("| 0.2 / 0.2 / 0.5 | 1 / 4 / 6 |") and b.endswith("| — / — / — | 1 / 4 / 6 |")
    with pytest.raises(ValueError, match="no run logged bonus/rewrd; logged keys: env_steps, loss/entropy"):
        C.summary_markdown(dirs, metrics=["bonus/rewrd"])


def test_curves_bonus_metric_plots_each_settings_own_bonus(tmp_path):
    """``curves --metric bonus/KEY``: a RIDE run's ``ride/KEY``; in a program of several bonuses swept by
    ``coefs.bonus_pick``, each setting's own (setting 1 picks ICM); an unlogged key names the convention."""
    rows = [{"env_steps": 100 * (i + 1), "run": 0, "setting": g, "params": {"coefs.bonus_pick": float(g)},
             "ride/impact": 1.0 + i, "icm/impact": 10.0 + i} for g in (0, 1) for i in range(3)]
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "config.json").write_text(json.dumps({"config": {"bonus": "ride+icm"}}))
    (tmp_path / "a" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    res = C.learning_curves([tmp_path / "a"], tmp_path / "out", metric="bonus/impact", threshold=11.5)
    (s,) = res["series"]
    assert s["metric"][0]["mean"].tolist() == [1.0, 2.0, 3.0] and s["metric"][1]["mean"].tolist() == [10.0, 11.0, 12.0]
    assert s["frames_to"][0]["frames"] == {0: None} and s["frames_to"][1]["frames"] == {0: 300}
    with pytest.raises(ValueError, match="bonus/impakt.*own bonus prefix"):
        C.learning_curves([tmp_path / "a"], tmp_path / "out", metric="bonus/impakt")


def test_stretches_sum_goal_reaches_and_average_metrics_between_the_edges(tmp_path, capsys):
    """``stretches``: per stretch (edges[i], edges[i + 1]] of frames, goal reaches summed over seeds and the plain
    mean of each metric's logged values; a stretch past a run's end is None; edges are checked."""
    nan = float("nan")
    rows = [  # 2 seeds, logs at 100, 200, 300, 400 frames
        {"env_steps": 100, "run": 0, "train/success": 0.5, "train/episodes": 2, "ride/impact": 1.0},
        {"env_steps": 100, "run": 1, "train/success": nan, "train/episodes": 0, "ride/impact": 3.0},
        {"env_steps": 200, "run": 0, "train/success": 1.0, "train/episodes": 3, "ride/impact": nan},
        {"env_steps": 300, "run": 1, "train/success": 0.25, "train/episodes": 4, "ride/impact": 5.0},
        {"env_steps": 400, "run": 0, "train/success": 0.0, "train/episodes": 1, "ride/impact": 7.0},
    ]
    m = C.stretch_means(rows, [0, 100, 300, 1000, 2000], ["ride/impact", "absent"])
    # (0, 100]: 1 goal, impact (1 + 3) / 2; (100, 300]: 3 + 1, impact 5 (NaN skipped); (300, 1000]: 0, 7; none after
    assert m["goal reaches"] == [1.0, 4.0, 0.0, None]
    assert m["ride/impact"] == [2.0, 5.0, 7.0, None] and m["absent"] == [None] * 4
    for bad in ([0], [0, 100, 100], [-1, 100]):
        with pytest.raises(ValueError, match="increasing"):
            C.stretch_means(rows, bad, [])
    assert C.parse_frames("1.5M") == 1_500_000 and C.parse_frames("3e7") == 30_000_000 and C.parse_frames("500k") == 500_000
    for bad in ("1.5x", "-3", "0.5"):
        with pytest.raises(ValueError, match="frame count"):
            C.parse_frames(bad)
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "config.json").write_text(json.dumps({"config": {"bonus": "ride"}}))
    (tmp_path / "a" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert A.main(["stretches", str(tmp_path / "a"), "--edges", "0", "100", "300", "1k", "--metrics",
                   "bonus/impact", "--labels", "RIDE"]) == 0
    head, _, goals, impact = capsys.readouterr().out.splitlines()
    assert head == "| metric | run | 0-100 | 100-300 | 300-1k |"
    assert goals == "| goal reaches | RIDE | 1 | 4 | 0 |" and impact == "| bonus/impact | RIDE | 2 | 5 | 7 |"
    with pytest.raises(ValueError, match="no run logged bonus/impakt"):
        C.stretches_markdown([tmp_path / "a"], [0, 100], ["bonus/impakt"])
    assert A.main(["stretches", str(tmp_path / "a"), "--edges", "0", "1x"]) == 2
    # --per-seed: the same stretches, one row per run of the directory (these rows log no seed: the run index)
    assert A.main(["stretches", str(tmp_path / "a"), "--edges", "0", "100", "300", "1k", "--metrics",
                   "bonus/impact", "--labels", "RIDE", "--per-seed"]) == 0
    assert capsys.readouterr().out.splitlines()[2:] == [
        "| goal reaches | RIDE seed 0 | 1 | 3 | 0 |", "| goal reaches | RIDE seed 1 | 0 | 1 | — |",
        "| bonus/impact | RIDE seed 0 | 1 | — | 7 |", "| bonus/impact | RIDE seed 1 | 3 | 5 | — |"]
    seeded = [{**r, "seed": 40 + r["run"]} for r in rows]
    (tmp_path / "a" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in seeded))
    table = C.stretches_markdown([tmp_path / "a"], [0, 1000], [], ["RIDE"], per_seed=True)
    assert table.splitlines()[2:] == ["| goal reaches | RIDE seed 40 | 4 |", "| goal reaches | RIDE seed 41 | 1 |"]


def test_summary_of_a_sweep_directory_has_one_row_per_setting(tmp_path, capsys):
    """A sweep's settings are not pooled: each gets its own row, counted from its own rows only,
    and named by its swept values."""
    rows = [{"env_steps": 100, "run": g, "seed": 0, "setting": g, "params": {"lr": lr}, "train/success": succ,
             "train/episodes": 4} for g, (lr, succ) in enumerate([(1e-4, 0.0), (2e-3, 0.5)])]
    (tmp_path / "part-000").mkdir()
    (tmp_path / "part-000" / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert C.run_summary(rows, windows=1, setting=1)["successes"] == 2
    assert A.main(["summary", str(tmp_path / "part-000")]) == 0
    _, _, a, b = capsys.readouterr().out.splitlines()
    assert a.startswith("| part-000 [lr=0.0001] | 0.00M | 0 / 4 |")
    assert b.startswith("| part-000 [lr=0.002] | 0.00M | 2 / 4 |")
    (tmp_path / "part-000" / "config.json").write_text(json.dumps({"config": {"bonus": "none", "algo": "impala"}}))
    C.learning_curves([tmp_path / "part-000"], tmp_path / "c", threshold=0.4)
    table = (tmp_path / "c" / "frames_to.md").read_text()
    assert "| none (impala) [lr=0.0001] | None | 0/1 | never |" in table
    assert "| none (impala) [lr=0.002] | None | 1/1 | 100 |" in table
    # the sweep's own folder (sweep.json beside its parts) stands for its parts, under the sweep's name
    (tmp_path / "sweep.json").write_text("{}")
    assert A.main(["summary", str(tmp_path)]) == 0
    _, _, a, b = capsys.readouterr().out.splitlines()
    assert a.startswith(f"| {tmp_path.name} [lr=0.0001] | 0.00M | 0 / 4 |")
    assert b.startswith(f"| {tmp_path.name} [lr=0.002] | 0.00M | 2 / 4 |")
    C.learning_curves([tmp_path], tmp_path / "c2", threshold=0.4)
    assert "| none (impala) [lr=0.002] | None | 1/1 | 100 |" in (tmp_path / "c2" / "frames_to.md").read_text()


def test_read_metrics_falls_back_to_the_gzipped_results_copy_but_a_live_run_dir_does_not(tmp_path):
    """Results folders keep ``metrics.jsonl.gz``: the readers take it where ``metrics.jsonl`` is absent
    (a cut last line still drops only itself); a live run directory reads its own file only."""
    import gzip

    from jaxrl_gen.rundir import RunDir, read_metrics

    rows = [{"update": 0, "env_steps": 8}, {"update": 1, "env_steps": 16}]
    text = "".join(json.dumps(r) + "\n" for r in rows)
    (tmp_path / "metrics.jsonl.gz").write_bytes(gzip.compress((text + '{"upd').encode()))
    assert read_metrics(tmp_path) == rows and C._metrics(tmp_path) == rows
    assert RunDir(tmp_path).read_metrics() == []
    (tmp_path / "metrics.jsonl").write_text(json.dumps(rows[0]) + "\n")
    assert read_metrics(tmp_path) == rows[:1] == RunDir(tmp_path).read_metrics()
    with pytest.raises(FileNotFoundError, match="metrics.jsonl.gz"):
        C._metrics(tmp_path / "none")


def test_run_config_names_the_directory_when_config_json_is_not_a_runs(tmp_path):
    with pytest.raises(FileNotFoundError, match=f"{tmp_path} is not a run directory"):
        C.run_config(tmp_path)
    (tmp_path / "config.json").write_text('{"sweep": {}}')
    with pytest.raises(ValueError, match=r"has no 'config' entry \(keys: \['sweep'\]\)"):
        C.run_config(tmp_path)
    (tmp_path / "config.json").write_text('{"config": {"bonus": "ride"}}')
    assert C.run_config(tmp_path) == {"bonus": "ride"}


def test_rolling_mean_over_the_last_episodes_weights_logs_by_their_episode_counts():
    # run 0: one lucky episode first (success 1 of 1), then 0 of 4, then 4 of 4
    rows = [{"env_steps": 100 * (i + 1), "run": 0, "m": v, "train/episodes": n}
            for i, (v, n) in enumerate([(1.0, 1), (0.0, 4), (float("nan"), 0), (1.0, 4)])]
    (runs,) = C.per_seed(rows, "m", episodes=5).values()
    xs, vals = runs[0]
    # no point before 5 episodes; at 200: (1 + 0) / 5; at 300 (no episode ended) the same;
    # at 400: the logs at 200..400 hold 8 >= 5 -> 4 / 8
    assert xs.tolist() == [200, 300, 400] and np.allclose(vals, [0.2, 0.2, 0.5])
    (t,) = C.frames_to(rows, "m", 0.9).values()
    assert t["frames"] == {0: 100}  # per-log values count the lucky episode as solved
    (t5,) = C.frames_to(rows, "m", 0.9, episodes=5).values()
    assert t5["frames"] == {0: None} and t5["final"] == {0: 0.5}


def test_runs_table_has_a_setting_column_only_for_a_sweep():
    """``runs.md`` names each run's sweep setting where there are several, and its mean row stays aligned."""
    base = {"bonus": "ride", "algo": "ppo", "env": "MultiRoom-N2-S4", "level": 0, "episodes": 2, "policy_seed": 0,
            "rooms_in_level": 2, "mean_std": {k: {"mean": 0.5, "std": 0.5} for k in A.RUN_COLUMNS}}
    for extra, head in (({}, ("run", "seed")), ({"setting": 1}, ("run", "seed", "setting"))):
        rows = [{"run": r, "seed": r, **extra, **{k: float(r) for k in A.RUN_COLUMNS}} for r in (0, 1)]
        lines = A.runs_markdown({**base, "runs": rows}).splitlines()
        table = [line for line in lines if line.startswith("|")]
        assert table[0] == "| " + " | ".join(head + A.RUN_COLUMNS) + " |"
        assert {line.count("|") for line in table} == {len(head) + len(A.RUN_COLUMNS) + 1}
        assert table[-1].startswith("| mean +- std |") and table[-1].endswith("| 0.5 +- 0.5 |")
    # cells: 4 significant digits, '-' where a value is missing (a run without a bonus has no reward column)
    rows = [{"run": 0, "seed": 0, **{k: 1 / 3 for k in A.RUN_COLUMNS}, "mean_int_reward_per_step": None}]
    assert A.runs_markdown({**base, "runs": rows}).splitlines()[-2].endswith("| 0.3333 | - |")


def test_bonus_metrics_resolve_to_each_settings_own_bonus():
    """``bonus/KEY`` names the run's bonus; in a program of several (``ride+icm``), the setting's pick."""
    from jaxrl_gen.analysis.curves import _resolve_metrics

    cfg = {"bonus": "ride+icm", "coefs": {}}
    assert _resolve_metrics(["bonus/reward", "loss/entropy"], cfg, {"coefs.bonus_pick": 1.0}) == [
        "icm/reward", "loss/entropy"]
    assert _resolve_metrics(["bonus/reward"], cfg, {}) == ["ride/reward"]
    assert _resolve_metrics(["bonus/impact"], {"bonus": "count", "coefs": {}}) == ["count/impact"]


def test_settings_of_a_multi_bonus_program_are_labelled_by_the_picked_bonus():
    """A swept ``coefs.bonus_pick`` reads as the bonus it picks, where the program holds several; otherwise as is."""
    from jaxrl_gen.report import params_label

    assert params_label({"coefs.bonus_pick": 1, "lr": 3e-4}, "ride+icm") == "bonus=icm, lr=0.0003"
    assert params_label({"coefs.bonus_pick": 0.0}, "ride+icm+count") == "bonus=ride"
    assert params_label({"coefs.bonus_pick": 0}, "ride") == "coefs.bonus_pick=0"
    assert params_label({}, "ride+icm") == "default"


def test_learning_curves_of_a_multi_bonus_program_plot_its_distinct_states(tmp_path):
    """A ``ride+icm`` program logs ``ride/distinct_states`` and ``icm/distinct_states`` (the same counts); the
    curves' distinct-states panel reads the first."""
    (tmp_path / "config.json").write_text(json.dumps({"config": {"bonus": "ride+icm", "algo": "impala",
                                                                 "env": "MultiRoom-N2-S4", "coefs": {}}}))
    rows = [{"run": 0, "seed": 0, "setting": 0, "update": u, "env_steps": 100 * (u + 1), "train/success": 0.5,
             "train/episodes": 2.0, "ride/distinct_states": 3.0 + u, "icm/distinct_states": 3.0 + u} for u in range(4)]
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = C.learning_curves([tmp_path], tmp_path / "curves")
    distinct = out["series"][0]["distinct"]
    assert distinct and list(next(iter(distinct.values()))["mean"]) == [3.0, 4.0, 5.0, 6.0]


def test_runs_table_of_a_multi_bonus_program_gives_each_bonus_its_mean():
    """In a program of several bonuses the runs table names each run's bonus and gives a mean per
    bonus (the mean over all runs mixes methods); a one-bonus table keeps its one mean row."""
    rows = [{"run": r, "seed": r, "setting": r // 2, "bonus": b, **{k: float(r) for k in A.RUN_COLUMNS}}
            for r, b in enumerate(["ride", "ride", "icm", "icm"])]
    stats = A.run_stats(rows)
    assert stats["success_rate"] == {"mean": 1.5, "std": pytest.approx(np.std([0, 1, 2, 3]))}
    assert A.run_stats([{**rows[0], "mean_rooms_reached": None}])["mean_rooms_reached"] is None
    by = A.run_stats_by_bonus(rows)
    assert list(by) == ["ride", "icm"] and by["icm"]["success_rate"] == {"mean": 2.5, "std": 0.5}
    table = {"bonus": "ride+icm", "algo": "ppo", "env": "MultiRoom-N7-S4", "level": 0, "episodes": 2, "policy_seed": 0,
             "rooms_in_level": 7, "runs": rows, "mean_std": stats, "mean_std_by_bonus": by}
    md = A.runs_markdown(table)
    assert "| run | seed | setting | bonus | success_rate |" in md and "| 2 | 2 | 1 | icm | 2 |" in md
    assert "| mean +- std (ride) |  |  |  | 0.5 +- 0.5 |" in md and "| mean +- std (icm) |  |  |  | 2.5 +- 0.5 |" in md
    assert "| mean +- std |" not in md
    one = {**table, "bonus": "ride", "runs": [{k: v for k, v in row.items() if k != "bonus"} for row in rows[:2]],
           "mean_std": by["ride"]}
    del one["mean_std_by_bonus"]
    assert "| mean +- std |  |  | 0.5 +- 0.5 |" in A.runs_markdown(one)
