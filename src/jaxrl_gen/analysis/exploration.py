"""How a trained exploration agent behaves and what its bonus rewards (thesis ch. 5, Fig. 5.5-5.9,
Tables 5.1 and 5.2), from a run directory.

Per-level analysis::

    python -m jaxrl_gen.analysis.exploration RUN_DIR [--run 0|all|0,2] [--level 0] [--episodes 100]
                                             [--seed 0] [--attribute from|to] [--out DIR]

loads the run's config and latest checkpoint, rebuilds its :class:`~jaxrl_gen.algos.core.Trainer`
and takes run ``--run`` (the index along the runs axis: seed ``cfg.seed + run`` for a plain run;
``all`` or a comma list plays each of those runs with one compiled player, see :func:`analyse_runs`).
It plays ``--episodes`` episodes of the trained *stochastic* policy on the one level ``--level``
(a level seed, i.e. one "random environment" of the task), all episodes vmapped in one jitted
``lax.scan`` of the env's ``max_steps`` steps, steps after an episode's end masked out. The
intrinsic reward of every transition is the run's own bonus computed as in training: the same
module (``trainer.algo.intrinsic``) with its trained parameters from the checkpoint, fresh
per-episode tables from ``init_episodic`` updated by ``on_step`` (``count`` starts from the run's
trained lifetime table, and masked steps are taken back out of it), then ``reward``. Written to
``--out`` (default ``RUN_DIR/analysis``):

* ``per_action.md`` / ``per_action.json``: the mean intrinsic reward per MiniGrid action (left,
  right, forward, pickup, drop, toggle, done) over all live steps of all episodes, with step
  counts, the std over steps and the std of the per-episode means (Table 5.1); the thesis's groups
  (turns, forward, interactions); and the interactions that changed the world by object (open
  door, pick up key, drop key, ...; Table 5.2);
* ``reward_heatmap.png``: the level's first state rendered in dimmed grey with, per cell, the
  intrinsic reward received there *summed over the episodes and divided by their number* (reward
  per episode) in three additive colour channels, as Fig. 5.6/5.7: interactions
  (toggle/pickup/drop) green, forward blue, turns red (``done`` is not drawn), all on one scale
  (three colour bars). A reward is drawn at the cell the agent acted from (``--attribute from``,
  default) or the cell it ended in (``to``; differs only for ``forward``). Letters: A start, G
  goal, D doors, K keys (also inside boxes), B balls, X boxes; the goal/target cell is outlined
  in yellow. Not written for a run without a bonus;
* ``visits_heatmap.png``: state-visitation counts per cell, summed over the episodes (every
  state an episode occupied, its first included), log colour scale (Fig. 5.9);
* ``summary.json``: episodes, success rate, mean length and return, the mean number of distinct
  full states (``env.full_obs``: grid, position, direction) visited per episode
  (``mean_distinct_states``, first state included; ``mean_distinct_states_bonus``: the bonus's
  own ``<bonus>/distinct_states`` definition, which does not count the first state), and the rooms
  reached: per episode 1 + the most doors that a shortest path from the start crosses to a cell the
  episode occupied (:func:`door_depth`; in MultiRoom's chain, the index of the furthest room entered;
  Fig. 5.9's reading), as ``mean_rooms_reached``, per-count episode numbers and ``rooms_in_level``.

Learning curves (``curves``), run summaries (``summary``) and runs compared over the same stretches of
frames (``stretches``) of several run directories are :mod:`jaxrl_gen.analysis.curves`; the CLI below
serves all four. Tables are
:mod:`jaxrl_gen.analysis.tables`, figures :mod:`jaxrl_gen.analysis.figures`.

:func:`analyse` is the same as a function; it returns the recorded arrays (``[T, E]`` per step,
``[E]`` per episode) with the tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.algos import exploration as X
from jaxrl_gen.algos.plugins import Transition
from jaxrl_gen.analysis.curves import METRICS_COMMANDS, metrics_main
from jaxrl_gen.analysis.figures import door_depth, first_state, reward_heatmap, rooms_reached, visits_heatmap
from jaxrl_gen.analysis.tables import fmt, per_action_table, table_markdown
from jaxrl_gen.config import picked_bonus


# ----------------------------------------------------------------------------- loading
def load_runs(run_dir: str | Path):
    """``(trainer, state, runs, info)``: the run's Trainer, the latest checkpoint's TrainState with its
    leading runs axis, the list of runs (``{"run", "seed", ...}``) and ``info`` (config extras and
    checkpoint meta). One load serves every run of the directory."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
    from jaxrl_gen.rundir import RunDir

    path = Path(run_dir)
    rd = RunDir(path)
    cfg, extra = rd.read_config()
    if not rd.has_checkpoint():
        raise FileNotFoundError(f"{path}: no checkpoint (checkpoint/meta.json)")
    trainer = Trainer(cfg)
    runs = extra.get("runs") or [{"run": i, "seed": cfg.seed + i} for i in range(cfg.num_seeds)]
    # the state's structure and shapes without running (or compiling) init
    template = jax.eval_shape(trainer.init, run_keys(cfg, len(runs)), batch_hparams(cfg, len(runs)))
    state, meta = rd.load_checkpoint(template)
    info = {"checkpoint": meta, **{k: v for k, v in extra.items() if k != "runs"}}
    return trainer, state, runs, info


def _check_run(run: int, n: int) -> None:
    if not 0 <= run < n:
        raise ValueError(f"--run {run}: the run directory holds runs 0..{n - 1}")


def _pick(state: Any, run: int) -> Any:
    """Run ``run`` of a state with a leading runs axis, sliced where it lies (no host round trip)."""
    return jax.tree_util.tree_map(lambda x: jnp.asarray(x[run]), state)


def load_run(run_dir: str | Path, run: int = 0):
    """``(trainer, state, info)``: the run's Trainer, the latest checkpoint's TrainState of run
    index ``run`` (leading runs axis removed) and ``info`` (config extras, checkpoint meta and
    ``run_info``)."""
    trainer, state, runs, info = load_runs(run_dir)
    _check_run(run, len(runs))
    return trainer, _pick(state, run), {"run_info": runs[run], **info}


# ----------------------------------------------------------------------------- playing
def _where_env(live: jax.Array, new: jax.Array, old: jax.Array) -> jax.Array:
    return jnp.where(live.reshape(live.shape + (1,) * (new.ndim - 1)), new, old)


def _keep_finished(module: Any, new: Any, old: Any, live: jax.Array, tr: Transition) -> Any:
    """Episodic state after a step: per-env entries change only for live episodes; a shared
    lifetime table (``count``) keeps the live episodes' visits only."""
    n = live.shape[0]
    if isinstance(new, dict) and "lifetime" in new:
        rest = {k: v for k, v in new.items() if k != "lifetime"}
        out = _keep_finished(module, rest, {k: v for k, v in old.items() if k != "lifetime"}, live, tr)
        keys = module.key_fn(tr.next_env_state, tr.next_obs)
        out["lifetime"] = X.global_visit(old["lifetime"], keys, live)[0]
        return out
    return jax.tree_util.tree_map(
        lambda a, b: _where_env(live, a, b) if a.ndim >= 1 and a.shape[0] == n else a, new, old)


def make_player(trainer: Any, episodes: int):
    """A jitted ``play(state, level, key) -> (rec, int_rewards, per_episode)`` for ``episodes``
    episodes of ``trainer``'s policy on one level; see the module docstring."""
    from jaxrl_gen.envs.minigrid import engine as E
    from jaxrl_gen.envs.spaces import Discrete

    env, params, net = trainer.env, trainer.env_params, trainer.net
    if not isinstance(trainer.action_space, Discrete) or not hasattr(env, "full_obs"):
        raise ValueError(f"{trainer.cfg.env}: the exploration analysis needs a MiniGrid task (grid state, 7 actions)")
    T, n = int(params.max_steps), int(episodes)
    mods = trainer.algo.intrinsic
    key_fn = X.key_function(env)
    step_env = jax.vmap(env.step, in_axes=(0, 0, 0, None))
    dir_vec = jnp.asarray(E.DIR_TO_VEC)
    rows = jnp.arange(n)

    def play(state, level, key):
        obs, env_state = jax.vmap(env.reset_to_level, in_axes=(0, None))(jnp.full((n,), level, jnp.int32), params)
        episodic = {}
        for m in mods:
            ep = m.init_episodic(n, obs, env_state)
            if isinstance(ep, dict) and "lifetime" in ep:  # count: the trained lifetime table
                ep = {**ep, "lifetime": state.episodic[m.name]["lifetime"]}
            episodic[m.name] = ep
        no = jnp.zeros(n, bool)
        seen, _, _ = X.episodic_visit(X.episodic_init(n, T + 2), key_fn(env_state, obs), no)

        def step(c, k):
            obs, st, carry, episodic, seen, live = c
            k_act, k_env = jax.random.split(k)
            carry, out = net.apply(state.params, carry, trainer._prep_obs(state.obs_stats, obs), no)
            action = net.dist(out.dist_params).sample(seed=k_act)
            nobs, nst, reward, term, trunc, info = step_env(
                jax.random.split(k_env, n), st, trainer._to_env_action(action), params)
            done = term | trunc
            tr = Transition(obs, action, nobs, done, nobs, nst, nst)
            new_ep, feats = {}, {}
            for m in mods:
                e, feats[m.name] = m.on_step(state.intr[m.name], episodic[m.name], tr)
                new_ep[m.name] = _keep_finished(m, e, episodic[m.name], live, tr)
            seen_new, _, _ = X.episodic_visit(seen, key_fn(nst, nobs), no)
            seen = jax.tree_util.tree_map(lambda a, b: _where_env(live, a, b), seen_new, seen)
            s, s2 = X.base_state(st), X.base_state(nst)
            front = s.pos + dir_vec[s.dir]
            fcell = s.grid[rows, front[:, 0], front[:, 1]]
            rec = {
                "obs": obs, "next_obs": nobs, "intrinsic": feats, "action": action, "live": live,
                "done": done & live, "reward": jnp.where(live, reward, 0.0), "success": info["success"] & live,
                "pos": s.pos, "dir": s.dir, "next_pos": s2.pos,
                "changed": jnp.any(s.grid != s2.grid, axis=(1, 2)) | (s.carrying != s2.carrying),
                "front_type": E.cell_type(fcell), "front_state": E.cell_state(fcell),
                "carry_type": E.cell_type(s.carrying),
            }
            return (nobs, nst, carry, new_ep, seen, live & ~done), rec

        init = (obs, env_state, net.initial_carry(n), episodic, seen, jnp.ones(n, bool))
        (_, _, _, _, seen, _), rec = jax.lax.scan(step, init, jax.random.split(key, T))
        traj = {"action": rec["action"], "raw_obs": rec.pop("obs"), "next_obs": rec.pop("next_obs"),
                "intrinsic": rec["intrinsic"], "done": rec["done"]}
        live = rec["live"]
        r_int = {m.name: jnp.where(live, m.reward(state.intr[m.name], traj), jnp.nan) for m in mods}
        feats = rec.pop("intrinsic")
        per_ep = {"length": live.sum(0), "success": rec["success"].any(0), "return": rec["reward"].sum(0),
                  "distinct_states": seen["size"]}
        for name, f in feats.items():
            if "distinct" in f:  # the bonus's own count at the episode's last step
                per_ep[f"distinct_states_{name}"] = jnp.sum(jnp.where(rec["done"], f["distinct"], 0), 0)
        return rec, r_int, per_ep

    return jax.jit(play)



# ----------------------------------------------------------------------------- analysis
@dataclasses.dataclass(frozen=True)
class PlayOptions:
    """How a trained policy is played for the analysis: on level seed ``level``, ``episodes`` episodes with
    policy seed ``seed``; ``attribute`` says whether a step's reward is drawn at the cell it starts from or
    moves to. Checked when made, before anything is loaded or compiled."""

    level: int = 0
    episodes: int = 100
    seed: int = 0
    attribute: str = "from"

    def __post_init__(self) -> None:
        if self.attribute not in ("from", "to"):
            raise ValueError(f"--attribute {self.attribute!r}: one of from, to")
        if self.episodes < 1:
            raise ValueError(f"--episodes {self.episodes}: at least 1")


def analyse(run_dir: str | Path, run: int = 0, level: int = 0, episodes: int = 100, out: str | Path | None = None,
            seed: int = 0, attribute: str = "from") -> dict[str, Any]:
    """Play, tabulate and plot (see the module docstring). Returns ``arrays`` (numpy: per step
    ``[T, E]`` ``action``, ``live``, ``done``, ``pos``/``next_pos`` ``[T, E, 2]``, ``dir``,
    ``changed``, ``front_type``, ``front_state``, ``carry_type``, ``reward``, ``success``,
    ``int_reward`` (NaN where not live; absent without a bonus); per episode ``[E]`` ``length``,
    ``success``, ``return``, ``distinct_states``, ``rooms_reached``), ``table``, ``summary`` and ``files``."""
    opts = PlayOptions(level, episodes, seed, attribute)
    trainer, state, info = load_run(run_dir, run)
    out = Path(out) if out is not None else Path(run_dir) / "analysis"
    return _analyse_state(trainer, state, info, make_player(trainer, episodes), opts, run_dir=run_dir, run=run,
                          out=out)


def _analyse_state(trainer: Any, state: Any, info: dict[str, Any], play: Any, opts: PlayOptions, *,
                   run_dir: str | Path, run: int, out: Path) -> dict[str, Any]:
    """:func:`analyse` of one loaded run with a player made by :func:`make_player`."""
    cfg = trainer.cfg
    level, episodes, seed, attribute = opts.level, opts.episodes, opts.seed, opts.attribute
    out.mkdir(parents=True, exist_ok=True)
    rec, r_int, per_ep = jax.device_get(play(state, jnp.int32(level), jax.random.PRNGKey(seed)))
    arrays = {k: np.asarray(v) for k, v in {**rec, **per_ep}.items()}
    bonus = picked_bonus(cfg.bonus, cfg.coefs, info["run_info"].get("params"))  # of several, the one it learned from
    for name, r in r_int.items():
        arrays["int_reward" if name == bonus else f"int_reward_{name}"] = np.asarray(r)
    r = arrays.get("int_reward")
    table = per_action_table(arrays, r)
    update = info["checkpoint"].get("update")
    what = f"{bonus or 'no bonus'} ({cfg.algo}) on {cfg.env}"
    head = (f"# Intrinsic reward per action: {what}, level {level}\n\n"
            f"{episodes} episodes of the trained stochastic policy of run {run} (seed {info['run_info'].get('seed')}, "
            f"checkpoint after update {update}) on level seed {level}; all live steps of all episodes, steps after "
            f"an episode's end excluded.")
    if r is None:
        head += "\n\nThe run has no exploration bonus: step counts only."
    else:
        head += f" Reward: the run's `{bonus}` bonus as in training (before `int_coef` = {cfg.int_coef})."
    files = {"per_action.md": out / "per_action.md", "per_action.json": out / "per_action.json"}
    files["per_action.md"].write_text(table_markdown(table, head))
    files["per_action.json"].write_text(json.dumps({"bonus": bonus, "env": cfg.env, "level": level, "run": run,
                                                    "episodes": episodes, **table}, indent=2))
    title = f"{what}, level {level}, run {run}, update {update}"
    heat = None
    if r is not None:
        files["reward_heatmap.png"] = out / "reward_heatmap.png"
        heat = reward_heatmap(trainer, level, arrays, r, files["reward_heatmap.png"], title, attribute)
    files["visits_heatmap.png"] = out / "visits_heatmap.png"
    visits = visits_heatmap(trainer, level, arrays, files["visits_heatmap.png"], title)
    arrays["visits"] = visits
    live = arrays["live"]
    summary = {
        "run_dir": str(run_dir), "env": cfg.env, "algo": cfg.algo, "bonus": bonus or "none", "run": run,
        "seed": info["run_info"].get("seed"), "checkpoint_update": update, "level": level, "episodes": episodes,
        "max_steps": int(live.shape[0]), "policy_seed": seed,
        "success_rate": float(arrays["success"].mean()), "mean_length": float(arrays["length"].mean()),
        "mean_return": float(arrays["return"].mean()),
        "mean_distinct_states": float(arrays["distinct_states"].mean()),
        "cells_visited": int((visits > 0).sum()),
    }
    s0 = first_state(trainer, level)
    depth = door_depth(s0.grid, s0.pos)
    arrays["rooms_reached"] = rooms_reached(depth, arrays)
    counts = np.bincount(arrays["rooms_reached"])
    summary["rooms_in_level"] = int(depth.max()) + 1
    summary["mean_rooms_reached"] = float(arrays["rooms_reached"].mean())
    summary["rooms_reached_episodes"] = {str(k): int(c) for k, c in enumerate(counts) if c}
    if bonus is not None and f"distinct_states_{bonus}" in arrays:
        summary["mean_distinct_states_bonus"] = float(arrays[f"distinct_states_{bonus}"].mean())
    if r is not None:
        summary["mean_int_reward_per_step"] = float(r[live].mean())
        summary["reward_heatmap"] = heat
    files["summary.json"] = out / "summary.json"
    files["summary.json"].write_text(json.dumps(summary, indent=2))
    return {"arrays": arrays, "table": table, "summary": summary, "files": {k: str(v) for k, v in files.items()}}


#: the per-run summary fields tabulated across runs by :func:`analyse_runs`
RUN_COLUMNS = ("success_rate", "mean_length", "mean_distinct_states", "cells_visited", "mean_rooms_reached",
               "mean_int_reward_per_step")


def analyse_runs(run_dir: str | Path, runs: Sequence[int] | None = None, level: int = 0, episodes: int = 100,
                 out: str | Path | None = None, seed: int = 0, attribute: str = "from") -> dict[str, Any]:
    """:func:`analyse` of several runs (seeds) of one directory (default: all), loaded once and played
    by one compiled player. Each run's files go to ``OUT/run{r}`` (default ``OUT`` = ``RUN_DIR/analysis``);
    ``OUT/runs.json`` and ``OUT/runs.md`` tabulate :data:`RUN_COLUMNS` per run (with its sweep setting
    where the directory holds several, and its bonus where a program holds several) and their mean and
    std over the runs (and over each bonus's runs: ``mean_std_by_bonus``); the play uses the
    directory's config for every run, as :func:`analyse` does. Returns ``{"results": [analyse's result
    per run], "table": ..., "files": ..., "run_dirs": [OUT/run{r}, ...]}``."""
    opts = PlayOptions(level, episodes, seed, attribute)
    trainer, state, all_runs, info = load_runs(run_dir)
    runs = list(range(len(all_runs))) if runs is None else [int(r) for r in runs]
    if not runs:
        raise ValueError("--run: no runs given")
    for r in runs:
        _check_run(r, len(all_runs))
    out = Path(out) if out is not None else Path(run_dir) / "analysis"
    run_dirs = [out / f"run{r}" for r in runs]
    play = make_player(trainer, episodes)
    results = [_analyse_state(trainer, _pick(state, r), {"run_info": all_runs[r], **info}, play, opts,
                              run_dir=run_dir, run=r, out=d) for r, d in zip(runs, run_dirs, strict=True)]
    # a sweep's runs differ in their setting (hyperparameters) as well as their seed, and the runs of a
    # program of several bonuses (``ride+icm``) in the bonus each learned from
    sweep = len({run.get("setting", 0) for run in all_runs}) > 1
    bonuses = list(dict.fromkeys(res["summary"]["bonus"] for res in results))
    rows = [{"run": res["summary"]["run"], "seed": res["summary"]["seed"],
             **({"setting": all_runs[r].get("setting", 0)} if sweep else {}),
             **({"bonus": res["summary"]["bonus"]} if len(bonuses) > 1 else {}),
             **{k: res["summary"].get(k) for k in RUN_COLUMNS}} for r, res in zip(runs, results, strict=True)]
    s0 = results[0]["summary"]
    table = {"run_dir": str(run_dir), "env": s0["env"], "algo": s0["algo"], "bonus": "+".join(bonuses), "level": level,
             "episodes": episodes, "policy_seed": seed, "rooms_in_level": s0["rooms_in_level"], "runs": rows,
             "mean_std": run_stats(rows)}
    if len(bonuses) > 1:  # the mean over all runs mixes methods: each bonus's own as well
        table["mean_std_by_bonus"] = run_stats_by_bonus(rows)
    files = {"runs.json": out / "runs.json", "runs.md": out / "runs.md"}
    files["runs.json"].write_text(json.dumps(table, indent=2))
    files["runs.md"].write_text(runs_markdown(table))
    return {"results": results, "table": table, "files": {k: str(v) for k, v in files.items()},
            "run_dirs": [str(d) for d in run_dirs]}


def runs_markdown(table: dict[str, Any]) -> str:
    """The table of :func:`analyse_runs` as markdown: one row per run, then mean +- std."""
    head = (f"# {table['bonus'] or 'no bonus'} ({table['algo']}) on {table['env']}, level {table['level']}: "
            f"{len(table['runs'])} runs\n\n{table['episodes']} episodes of each run's trained stochastic policy "
            f"(policy seed {table['policy_seed']}); rooms reached of {table['rooms_in_level']}.\n\n")
    cols = ("run", "seed") + tuple(c for c in ("setting", "bonus") if c in table["runs"][0]) + RUN_COLUMNS
    groups = table.get("mean_std_by_bonus") or {"": table["mean_std"]}
    means = [[f"mean +- std{f' ({b})' if b else ''}"] + [""] * (len(cols) - len(RUN_COLUMNS) - 1) + [
        "" if ms[k] is None else f"{fmt(ms[k]['mean'])} +- {fmt(ms[k]['std'])}" for k in RUN_COLUMNS]
        for b, ms in groups.items()]
    cells = [cols, ["---"] * len(cols), *([fmt(row[c]) for c in cols] for row in table["runs"]), *means]
    return head + "".join("| " + " | ".join(row) + " |\n" for row in cells)


def run_stats(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, float] | None]:
    """Mean and std over ``rows`` of each of :data:`RUN_COLUMNS` (None where no row has a value)."""
    stats = {}
    for k in RUN_COLUMNS:
        v = np.asarray([row[k] for row in rows if row[k] is not None], float)
        stats[k] = {"mean": float(v.mean()), "std": float(v.std())} if v.size else None
    return stats


def run_stats_by_bonus(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, float] | None]]:
    """:func:`run_stats` of each bonus's rows (by their ``bonus`` entry), in the order the bonuses first appear."""
    return {b: run_stats([row for row in rows if row["bonus"] == b]) for b in dict.fromkeys(r["bonus"] for r in rows)}


# ----------------------------------------------------------------------------- CLI
def _analyse_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m jaxrl_gen.analysis.exploration",
                                description="Intrinsic reward per action, reward and visitation heatmaps of a trained "
                                            "exploration agent on one level (see also: ... curves RUN_DIR...).")
    p.add_argument("run_dir", metavar="RUN_DIR")
    p.add_argument("--run", default="0", help="run index in the directory (seed = config seed + run); 'all' or a "
                                              "comma list (0,2) analyses several runs with one compile into "
                                              "OUT/run{r} plus OUT/runs.md, runs.json (mean +- std over runs)")
    p.add_argument("--level", type=int, default=0, help="level seed of the one level played")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0, help="PRNG seed of the policy's action sampling")
    p.add_argument("--attribute", choices=("from", "to"), default="from",
                   help="draw a step's reward at the cell acted from or the cell reached")
    p.add_argument("--out", help="output directory (default RUN_DIR/analysis)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in METRICS_COMMANDS:
        return metrics_main(argv)
    try:
        a = _analyse_parser().parse_args(argv)
        runs = _parse_runs(a.run)
        if a.run.strip().isdigit():  # one index: the single-run layout, files straight in OUT
            results = [analyse(a.run_dir, runs[0], a.level, a.episodes, a.out, a.seed, a.attribute)]
            files = list(results[0]["files"].values())
        else:
            many = analyse_runs(a.run_dir, runs, a.level, a.episodes, a.out, a.seed, a.attribute)
            results = many["results"]
            files = [f"{d}/" for d in many["run_dirs"]] + list(many["files"].values())
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    for res in results:
        s = res["summary"]
        print(f"run {s['run']}: {s['episodes']} episodes on level {s['level']}: success {s['success_rate']:.2f}, "
              f"mean length {s['mean_length']:.1f}, distinct states {s['mean_distinct_states']:.1f}, rooms reached "
              f"{s['mean_rooms_reached']:.2f} of {s['rooms_in_level']}")
    print("wrote " + ", ".join(files))
    return 0


def _parse_runs(text: str) -> list[int] | None:
    """``--run``: ``all`` (None), one index or a comma list of indices."""
    t = text.strip()
    if t == "all":
        return None
    try:
        return [int(x) for x in t.split(",")]
    except ValueError:
        raise ValueError(f"--run {text!r}: a run index, a comma list of indices (0,2) or 'all'") from None


if __name__ == "__main__":
    sys.exit(main())
