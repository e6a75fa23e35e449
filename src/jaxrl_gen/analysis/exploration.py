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

Learning curves of several runs::

    python -m jaxrl_gen.analysis.exploration curves RUN_DIR [RUN_DIR ...] [--out DIR]
                                             [--metric train/success] [--smooth 1] [--labels A B ...]

reads each run directory's ``metrics.jsonl`` (one method per directory, its seeds as the runs in
it) and writes ``DIR/curves.png`` (+ ``curves.json``): the metric against environment frames per
run, mean +- std over the seeds that logged a value there (updates where no episode ended log
none), one line per directory labelled ``bonus (algo)`` from its config;
and, where the runs log it, a second panel with the distinct states per episode
(``<bonus>/distinct_states``, Fig. 5.5). ``--smooth K`` averages each seed over its last ``K``
logged points first; ``--episodes E`` instead takes the thesis's rolling mean over each seed's last
``E`` finished episodes (logs weighted by ``train/episodes``, no point before the first ``E``). A directory literally named ``curves`` must be passed as ``./curves``.

What sparse-reward runs did, as one markdown table::

    python -m jaxrl_gen.analysis.exploration summary RUN_DIR [RUN_DIR ...] [--labels A B ...] [--windows 8] [--frames F]

prints per directory the frames per seed, goal reaches over all training episodes (in ``--windows``
equal spans of frames, or of the first ``--frames`` per seed, and per seed), distinct states per episode early / midway / late, and each
seed's last evaluation success (:func:`run_summary`), one row per setting of a sweep directory. Directories named ``curves`` or ``summary``
must be passed as ``./curves``, ``./summary``. For ``curves`` and ``summary`` a sweep's folder (``sweep.json`` and its
``part-*/``) stands for its parts, labelled with the sweep's name.

:func:`analyse` and :func:`learning_curves` are the same as functions; ``analyse`` returns the
recorded arrays (``[T, E]`` per step, ``[E]`` per episode) with the tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.algos import exploration as X
from jaxrl_gen.algos.plugins import Transition
from jaxrl_gen.config import bonus_parts, picked_bonus

ACTIONS = X.ACTION_NAMES
TURNS, FORWARD, INTERACT = (0, 1), (2,), (3, 4, 5)
GROUPS = {"turn left/right": TURNS, "forward": FORWARD, "interactions (pickup/drop/toggle)": INTERACT}
#: heatmap channels (R, G, B): turns red, interactions green, forward blue (Fig. 5.6/5.7)
CHANNELS = (("turn left/right", TURNS, (1.0, 0.0, 0.0)), ("interact (toggle/pickup/drop)", INTERACT, (0.0, 1.0, 0.0)),
            ("forward", FORWARD, (0.0, 0.0, 1.0)))


# ----------------------------------------------------------------------------- loading
def _read_json(path: Path) -> dict[str, Any]:
    if not path.exists():
        raise FileNotFoundError(f"{path.parent} is not a run directory (no {path.name})")
    return json.loads(path.read_text())


def load_runs(run_dir: str | Path):
    """``(trainer, state, runs, info)``: the run's Trainer, the latest checkpoint's TrainState with its
    leading runs axis, the list of runs (``{"run", "seed", ...}``) and ``info`` (config extras and
    checkpoint meta). One load serves every run of the directory."""
    from jaxrl_gen.algos.core import Trainer, batch_hparams, run_keys
    from jaxrl_gen.rundir import RunDir

    path = Path(run_dir)
    _read_json(path / "config.json")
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
    return jax.tree_util.tree_map(lambda x: jnp.asarray(np.asarray(x)[run]), state)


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


# ----------------------------------------------------------------------------- tables
def _stats(r: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    """Mean / std over the masked steps, and the std over episodes of the per-episode means."""
    steps = int(mask.sum())
    if steps == 0:
        return {"steps": 0, "mean": None, "std_steps": None, "std_episodes": None, "sum": 0.0}
    vals = r[mask]
    per_ep = [r[:, e][mask[:, e]].mean() for e in range(r.shape[1]) if mask[:, e].any()]
    return {"steps": steps, "mean": float(vals.mean()), "std_steps": float(vals.std()),
            "std_episodes": float(np.std(per_ep)), "sum": float(vals.sum())}


def _count(mask: np.ndarray) -> dict[str, Any]:
    return {"steps": int(mask.sum()), "mean": None, "std_steps": None, "std_episodes": None, "sum": None}


def interaction_events(rec: dict[str, np.ndarray]) -> np.ndarray:
    """``[T, E]`` labels of the interaction steps (``""`` elsewhere): what changed the world
    (``open door``, ``unlock door``, ``close door``, ``open box``, ``pick up key``, ``drop ball``,
    ...) or ``<action> (no effect)``."""
    from jaxrl_gen.envs.minigrid import engine as E

    names = {v: k for k, v in E.OBJECT_TO_IDX.items()}
    a, ch, ft, fs, ct = (rec[k] for k in ("action", "changed", "front_type", "front_state", "carry_type"))
    out = np.full(a.shape, "", dtype=object)
    door = {E.LOCKED: "unlock door", E.CLOSED: "open door", E.OPEN: "close door"}
    for idx in zip(*np.nonzero(rec["live"] & np.isin(a, INTERACT))):
        act = int(a[idx])
        if not ch[idx]:
            out[idx] = f"{ACTIONS[act]} (no effect)"
        elif act == E.TOGGLE:
            what = names.get(int(ft[idx]), "?")
            out[idx] = door.get(int(fs[idx]), "toggle door") if ft[idx] == E.DOOR else f"open {what}"
        elif act == E.PICKUP:
            out[idx] = f"pick up {names.get(int(ft[idx]), '?')}"
        else:
            what = names.get(int(ct[idx]), "?")
            out[idx] = f"drop {what}" if ft[idx] == E.EMPTY else f"{ACTIONS[act]} (changes grid)"
    return out


def per_action_table(rec: dict[str, np.ndarray], r_int: np.ndarray | None) -> dict[str, Any]:
    """Intrinsic reward per action, per group and per interaction event over the live steps."""
    live, a = rec["live"], rec["action"]
    f = (lambda m: _stats(r_int, m)) if r_int is not None else _count
    table: dict[str, Any] = {"actions": {name: f(live & (a == i)) for i, name in enumerate(ACTIONS)}}
    table["groups"] = {g: f(live & np.isin(a, idx)) for g, idx in GROUPS.items()}
    table["groups"]["interactions that changed the world"] = f(live & np.isin(a, INTERACT) & rec["changed"])
    table["groups"]["all steps"] = f(live)
    ev = interaction_events(rec)
    table["events"] = {e: f(ev == e) for e in sorted(set(ev[ev != ""].tolist()))}
    return table


def _fmt(v: Any) -> str:
    return "-" if v is None else f"{v:.4g}"


def table_markdown(table: dict[str, Any], head: str) -> str:
    cols = "| {} | steps | mean | std (steps) | std (episode means) |\n|---|---:|---:|---:|---:|\n"

    def row(k: str, s: dict[str, Any]) -> str:
        return f"| {k} | {s['steps']} | {_fmt(s['mean'])} | {_fmt(s['std_steps'])} | {_fmt(s['std_episodes'])} |\n"

    out = head + "\n\n## Per action (Table 5.1)\n\n" + cols.format("action")
    out += "".join(row(k, s) for k, s in table["actions"].items())
    out += "\n## Groups\n\n" + cols.format("group") + "".join(row(k, s) for k, s in table["groups"].items())
    out += "\n## Interactions by what they did (Table 5.2)\n\n"
    if table["events"]:
        out += cols.format("event") + "".join(row(k, s) for k, s in table["events"].items())
    else:
        out += "(no pickup, drop or toggle step)\n"
    return out


# ----------------------------------------------------------------------------- figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _first_state(trainer: Any, level: int) -> Any:
    """The level's first state (base env state, numpy leaves)."""
    _, st = trainer.env.reset_to_level(jnp.int32(level), trainer.env_params)
    return jax.tree_util.tree_map(np.asarray, X.base_state(st))


def _level(trainer: Any, level: int, tile: int):
    """The level's first state (base env state, numpy) and its render ``[H*tile, W*tile, 3]``."""
    s = _first_state(trainer, level)
    img = np.asarray(trainer.env.render(s, tile, highlight=False)).astype(np.float64) / 255.0
    # grey, so that colour in a figure only ever means the data (the goal tile is green)
    grey = img @ np.array([0.299, 0.587, 0.114])
    return s, np.repeat(grey[..., None], 3, -1)


def _crop(grid: np.ndarray) -> tuple[slice, slice]:
    """Cells ``[x, y]`` of the bounding box of the level's walls, doors and objects (MultiRoom
    leaves most of its 25x25 grid empty outside the rooms)."""
    from jaxrl_gen.envs.minigrid import engine as E

    xs, ys = np.nonzero(~np.isin(grid & 15, (E.EMPTY, E.UNSEEN)))
    if xs.size == 0:
        return slice(0, grid.shape[0]), slice(0, grid.shape[1])
    return slice(xs.min(), xs.max() + 1), slice(ys.min(), ys.max() + 1)


def _cells_to_pixels(a: np.ndarray, tile: int) -> np.ndarray:
    """``[W, H, ...]`` per cell -> ``[H*tile, W*tile, ...]`` image."""
    return np.repeat(np.repeat(np.swapaxes(a, 0, 1), tile, 0), tile, 1)


def _mark_cells(ax: Any, s: Any, xs: slice, ys: slice, tile: int) -> None:
    from matplotlib import patheffects
    from matplotlib.patches import Rectangle

    from jaxrl_gen.envs.minigrid import engine as E

    g = s.grid[xs, ys]
    t, inner = g & 15, (g >> 9) & 15
    letters = {E.DOOR: "D", E.KEY: "K", E.BALL: "B", E.BOX: "X", E.GOAL: "G"}
    fx = [patheffects.withStroke(linewidth=2.5, foreground="black")]
    target = int(s.target)
    for x in range(g.shape[0]):
        for y in range(g.shape[1]):
            c = int(t[x, y])
            letter = "K" if c == E.BOX and inner[x, y] == E.KEY else letters.get(c)
            if letter:
                ax.text((x + 0.5) * tile, (y + 0.5) * tile, letter, color="white", ha="center", va="center",
                        fontsize=max(7, tile // 2), fontweight="bold", path_effects=fx)
            if c == E.GOAL or (target and int(g[x, y]) == target):
                ax.add_patch(Rectangle((x * tile, y * tile), tile, tile, fill=False, ec="yellow", lw=2))
    px, py = int(s.pos[0]) - xs.start, int(s.pos[1]) - ys.start
    ax.text((px + 0.5) * tile, (py + 0.5) * tile, "A", color="white", ha="center", va="center",
            fontsize=max(7, tile // 2), fontweight="bold", path_effects=fx)


def _figure(img_cells: tuple[int, int], tile: int, ncb: int):
    plt = _plt()
    from matplotlib.gridspec import GridSpec

    w, h = img_cells
    side = max(4.0, min(9.0, 0.32 * max(w, h)))
    fig = plt.figure(figsize=(max(4.5, side * w / max(w, h)) + 1.6, max(3.8, side * h / max(w, h) + 1.0)))
    gs = GridSpec(ncb, 2, width_ratios=[24, 1], figure=fig, wspace=0.08, hspace=0.6)
    return plt, fig, fig.add_subplot(gs[:, 0]), [fig.add_subplot(gs[i, 1]) for i in range(ncb)]


def reward_heatmap(trainer: Any, level: int, rec: dict[str, np.ndarray], r_int: np.ndarray, path: Path,
                   title: str, attribute: str = "from", tile: int = 24) -> dict[str, Any]:
    """Fig. 5.6/5.7: per-cell intrinsic reward per episode in three colour channels."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LinearSegmentedColormap, Normalize

    s, img = _level(trainer, level, tile)
    W, H = s.grid.shape
    where = rec["pos"] if attribute == "from" else rec["next_pos"]
    episodes = rec["live"].shape[1]
    heat = np.zeros((W, H, 3))
    live, a = rec["live"], rec["action"]
    r = np.where(live, r_int, 0.0)
    for ch, (_, idx, _) in enumerate(CHANNELS):
        m = live & np.isin(a, idx)
        np.add.at(heat[..., ch], (where[..., 0][m], where[..., 1][m]), r[m])
    heat /= episodes
    vmax = float(heat.max()) if heat.max() > 0 else 1.0
    rgb = np.zeros((W, H, 3))
    for ch, (_, _, colour) in enumerate(CHANNELS):
        rgb += heat[..., ch : ch + 1] / vmax * np.asarray(colour)
    xs, ys = _crop(s.grid)
    base = img * 0.4
    comp = np.clip(base + _cells_to_pixels(rgb, tile), 0, 1)
    comp = comp[ys.start * tile : ys.stop * tile, xs.start * tile : xs.stop * tile]
    plt, fig, ax, caxes = _figure((xs.stop - xs.start, ys.stop - ys.start), tile, 3)
    ax.imshow(comp, interpolation="nearest")
    _mark_cells(ax, s, xs, ys, tile)
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    where_txt = "the cell acted from" if attribute == "from" else "the cell reached"
    ax.set_xlabel(f"intrinsic reward per episode at {where_txt} (sum over {episodes} episodes / {episodes})\n"
                  "A start, G goal, D door, K key, B ball, X box", fontsize=7)
    norm = Normalize(0, vmax)
    for cax, (label, _, colour) in zip(caxes, CHANNELS):
        cmap = LinearSegmentedColormap.from_list(label, [(0, 0, 0), colour])
        cb = fig.colorbar(ScalarMappable(norm, cmap), cax=cax)
        cb.set_label(label, fontsize=7)
        cb.ax.tick_params(labelsize=6)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return {"scale": "per-episode sum at cell", "vmax": vmax, "attribute": attribute,
            "per_channel_total": {label: float(heat[..., i].sum()) for i, (label, _, _) in enumerate(CHANNELS)}}


def visits_heatmap(trainer: Any, level: int, rec: dict[str, np.ndarray], path: Path, title: str,
                   tile: int = 24) -> np.ndarray:
    """Fig. 5.9: visits per cell over all episodes (first state of each episode included)."""
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import LogNorm

    plt = _plt()
    s, img = _level(trainer, level, tile)
    W, H = s.grid.shape
    counts = np.zeros((W, H), np.int64)
    live = rec["live"]
    first = rec["pos"][0]
    np.add.at(counts, (first[:, 0], first[:, 1]), 1)
    np.add.at(counts, (rec["next_pos"][..., 0][live], rec["next_pos"][..., 1][live]), 1)
    xs, ys = _crop(s.grid)
    norm = LogNorm(1, max(2, int(counts.max())))
    cmap = plt.get_cmap("inferno")
    colours = cmap(norm(np.maximum(counts, 1)))[..., :3]
    alpha = (counts > 0)[..., None] * 0.9
    base = img * 0.45
    comp = base * (1 - _cells_to_pixels(alpha, tile)) + _cells_to_pixels(colours * alpha, tile)
    comp = comp[ys.start * tile : ys.stop * tile, xs.start * tile : xs.stop * tile]
    plt, fig, ax, (cax,) = _figure((xs.stop - xs.start, ys.stop - ys.start), tile, 1)
    ax.imshow(np.clip(comp, 0, 1), interpolation="nearest")
    _mark_cells(ax, s, xs, ys, tile)
    ax.set_xticks([]), ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    ax.set_xlabel(f"visits per cell over {live.shape[1]} episodes (log scale)\n"
                  "A start, G goal, D door, K key, B ball, X box", fontsize=7)
    cb = fig.colorbar(ScalarMappable(norm, cmap), cax=cax)
    cb.set_label("visits", fontsize=8)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return counts


def door_depth(grid: np.ndarray, start: Sequence[int]) -> np.ndarray:
    """``[W, H]`` the fewest doors crossed on a path from ``start`` to each cell (-1: a wall, or not
    reachable through non-wall cells). In a chain of rooms such as MultiRoom's this is the room's
    index along the chain: 0 for the start room, k for room k and for the door that leads into it."""
    from collections import deque

    from jaxrl_gen.envs.minigrid import engine as E

    t = grid & 15
    W, H = t.shape
    depth = np.full((W, H), -1, np.int64)
    x0, y0 = int(start[0]), int(start[1])
    depth[x0, y0] = 0
    todo = deque([(x0, y0)])
    while todo:  # 0-1 breadth-first search: stepping onto a door costs 1, any other open cell 0
        x, y = todo.popleft()
        for nx, ny in ((x + 1, y), (x - 1, y), (x, y + 1), (x, y - 1)):
            if not (0 <= nx < W and 0 <= ny < H) or t[nx, ny] == E.WALL:
                continue
            d = depth[x, y] + int(t[nx, ny] == E.DOOR)
            if depth[nx, ny] < 0 or d < depth[nx, ny]:
                depth[nx, ny] = d
                (todo.append if d > depth[x, y] else todo.appendleft)((nx, ny))
    return depth


def rooms_reached(depth: np.ndarray, rec: dict[str, np.ndarray]) -> np.ndarray:
    """``[E]`` per episode: 1 + the largest door depth among the cells it occupied (first included),
    i.e. the furthest room reached in a chain of rooms (thesis Fig. 5.9's reading)."""
    live = rec["live"]
    d = np.where(live, depth[rec["next_pos"][..., 0], rec["next_pos"][..., 1]], 0)
    first = depth[rec["pos"][0][:, 0], rec["pos"][0][:, 1]]
    return np.maximum(d.max(0), first) + 1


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
    s0 = _first_state(trainer, level)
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
    where the directory holds several) and their mean and std over the runs; the play uses the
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
    # a sweep's runs differ in their setting (hyperparameters) as well as their seed
    sweep = len({run.get("setting", 0) for run in all_runs}) > 1
    rows = [{"run": res["summary"]["run"], "seed": res["summary"]["seed"],
             **({"setting": all_runs[r].get("setting", 0)} if sweep else {}),
             **{k: res["summary"].get(k) for k in RUN_COLUMNS}} for r, res in zip(runs, results, strict=True)]
    stats = {}
    for k in RUN_COLUMNS:
        v = np.asarray([row[k] for row in rows if row[k] is not None], float)
        stats[k] = {"mean": float(v.mean()), "std": float(v.std())} if v.size else None
    s0 = results[0]["summary"]
    table = {"run_dir": str(run_dir), "env": s0["env"], "algo": s0["algo"], "bonus": s0["bonus"], "level": level,
             "episodes": episodes, "policy_seed": seed, "rooms_in_level": s0["rooms_in_level"], "runs": rows,
             "mean_std": stats}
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
    cols = ("run", "seed") + (("setting",) if "setting" in table["runs"][0] else ()) + RUN_COLUMNS
    ms = table["mean_std"]
    mean = ["mean +- std"] + [""] * (len(cols) - len(RUN_COLUMNS) - 1) + [
        "" if ms[k] is None else f"{_fmt(ms[k]['mean'])} +- {_fmt(ms[k]['std'])}" for k in RUN_COLUMNS]
    cells = [cols, ["---"] * len(cols), *([_fmt(row[c]) for c in cols] for row in table["runs"]), mean]
    return head + "".join("| " + " | ".join(row) + " |\n" for row in cells)


# ----------------------------------------------------------------------------- curves
def _metrics(path: Path) -> list[dict[str, Any]]:
    from jaxrl_gen.rundir import read_metrics

    if not any((path / n).exists() for n in ("metrics.jsonl", "metrics.jsonl.gz")):
        raise FileNotFoundError(f"{path}: no metrics.jsonl or metrics.jsonl.gz")
    return read_metrics(path)


def _expand_sweeps(run_dirs: Sequence[str | Path]) -> list[tuple[Path, str]]:
    """``(run directory, default label)`` per run directory, with a sweep's folder (``sweep.json`` beside its
    ``part-*/`` programs) standing for its parts: labelled with the sweep's name, ``SWEEP/part-001`` where it has
    several."""
    from jaxrl_gen.rundir import sweep_parts

    out = []
    for d in map(Path, run_dirs):
        parts = sweep_parts(d)
        if not parts:
            out.append((d, d.name))
        out.extend((p, f"{d.name}/{p.name}" if len(parts) > 1 else d.name) for p in parts)
    return out


def _num(v: Any) -> float | None:
    """``v`` as a float, or None where it was not logged (None or NaN)."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def per_seed(rows: list[dict[str, Any]], key: str, smooth: int = 1,
             episodes: int = 0) -> dict[Any, dict[Any, tuple[np.ndarray, np.ndarray]]]:
    """``{setting: {run: (env_steps, values)}}``: metric ``key`` of each run (seed), sorted by
    ``env_steps`` and smoothed over its last ``smooth`` logged values; or, with ``episodes`` E > 0,
    the thesis's rolling mean over the last E finished episodes (each logged value is a mean over
    ``train/episodes`` episodes; whole logs are taken until they hold E, a log without episodes
    repeats the last mean, and points before the first E episodes are dropped, so a few lucky early
    episodes do not count as a solved task; a run that logs no ``train/episodes`` counts each
    logged value as one episode)."""
    by: dict[Any, dict[Any, list[tuple[int, float, float]]]] = {}
    for r in rows:
        v = r.get(key)
        logged = _num(v) is not None
        if episodes > 0 and key in r and "train/episodes" in r:
            # a log without finished episodes keeps the rolling mean where it was
            n = float(r["train/episodes"] or 0.0) if logged else 0.0
            v = v if n > 0 else 0.0
        elif logged:
            n = 1.0
        else:
            continue
        by.setdefault(r.get("setting", 0), {}).setdefault(r.get("run", 0), []).append((r["env_steps"], v, n))
    out: dict[Any, dict[Any, tuple[np.ndarray, np.ndarray]]] = {}
    for g, runs in by.items():
        for run, pts in runs.items():
            pts.sort()
            xs = np.array([x for x, _, _ in pts])
            vals = np.array([v for _, v, _ in pts], np.float64)
            if episodes > 0:
                n = np.array([c for _, _, c in pts], np.float64)
                cn, cv = np.concatenate([[0.0], np.cumsum(n)]), np.concatenate([[0.0], np.cumsum(n * vals)])
                # lo[i]: the latest start whose logs up to i hold >= E episodes (-1: not yet E)
                lo = np.searchsorted(cn, cn[1:] - episodes, side="right") - 1
                ok = np.nonzero(lo >= 0)[0]
                vals = (cv[ok + 1] - cv[lo[ok]]) / (cn[ok + 1] - cn[lo[ok]])
                xs = xs[ok]
            elif smooth > 1:
                c = np.concatenate([[0.0], np.cumsum(vals)])
                lo = np.maximum(np.arange(len(vals)) + 1 - smooth, 0)
                vals = (c[1:] - c[lo]) / (np.arange(len(vals)) + 1 - lo)
            if len(xs):
                out.setdefault(g, {})[run] = (xs, vals)
    return out


def seed_curves(rows: list[dict[str, Any]], key: str, smooth: int = 1, episodes: int = 0) -> dict[Any, dict[str, np.ndarray]]:
    """``{setting: {x, mean, std, n}}``: metric ``key`` against ``env_steps``, each run (seed)
    smoothed as in :func:`per_seed`, then mean and std over the runs at each x."""
    out = {}
    for g, runs in per_seed(rows, key, smooth, episodes).items():
        at: dict[int, list[float]] = {}
        for xs, vals in runs.values():
            for x, v in zip(xs.tolist(), vals):
                at.setdefault(x, []).append(float(v))
        xs = np.array(sorted(at))
        out[g] = {"x": xs, "mean": np.array([np.mean(at[x]) for x in xs]),
                  "std": np.array([np.std(at[x]) for x in xs]), "n": np.array([len(at[x]) for x in xs])}
    return out


def frames_to(rows: list[dict[str, Any]], key: str, threshold: float, smooth: int = 1,
              episodes: int = 0) -> dict[Any, dict[str, Any]]:
    """``{setting: {runs, reached, frames, final, lowest}}``: per run (seed), the first ``env_steps``
    at which the smoothed metric is >= ``threshold`` (None if never), its last smoothed value, and
    ``lowest``: ``(value, env_steps)`` of its lowest smoothed value from that point on (None if never
    reached), which tells a run that stayed solved from one that collapsed after solving."""
    out = {}
    for g, runs in per_seed(rows, key, smooth, episodes).items():
        frames, final, lowest = {}, {}, {}
        for run, (xs, vals) in sorted(runs.items()):
            hit = np.nonzero(vals >= threshold)[0]
            final[run] = float(vals[-1])
            if len(hit):
                low = hit[0] + int(np.argmin(vals[hit[0]:]))
                frames[run], lowest[run] = int(xs[hit[0]]), (float(vals[low]), int(xs[low]))
            else:
                frames[run], lowest[run] = None, None
        out[g] = {"runs": len(runs), "reached": sum(f is not None for f in frames.values()),
                  "frames": frames, "final": final, "lowest": lowest}
    return out


SIXTHS = (0, 3, 5)  # the first, fourth ("middle") and last sixth of the frames


def _sixth(env_steps: int, frames: int) -> int | None:
    """Index in :data:`SIXTHS` of the sixth of ``frames`` that ``env_steps`` falls in, or None."""
    k = int(6 * (env_steps - 1) // frames)
    return SIXTHS.index(k) if k in SIXTHS else None


def _span(rows: list[dict[str, Any]], frames: int | None, setting: int = 0) -> tuple[list[dict[str, Any]], int]:
    """The rows of sweep setting ``setting`` at or before ``frames`` (all of them where None) and the
    span: ``frames``, or the rows' last ``env_steps``."""
    rows = [r for r in rows if r.get("setting", 0) == setting]
    if frames is not None:
        if frames <= 0:
            raise ValueError(f"frames must be positive, got {frames}")
        rows = [r for r in rows if r["env_steps"] <= frames]
    if not rows:
        raise ValueError("no metrics rows" + (f" at or before {frames:,} frames" if frames is not None else ""))
    return rows, frames or max(r["env_steps"] for r in rows)


def sixth_means(rows: list[dict[str, Any]], keys: Sequence[str], frames: int | None = None,
                setting: int = 0) -> dict[str, list[float | None]]:
    """``{key: [mean in sixth 1, 4, 6]}``: the plain mean over all seeds' logged values of each
    metric (per-update means such as ``ride/reward`` or ``loss/entropy``) in the first, fourth and
    last sixth of the frames (``frames`` and ``setting`` as in :func:`run_summary`); None where nothing
    was logged."""
    rows, frames = _span(rows, frames, setting)
    acc = {k: np.zeros((len(SIXTHS), 2)) for k in keys}
    for r in rows:
        i = _sixth(r["env_steps"], frames)
        for k in keys:
            v = _num(r.get(k))
            if i is not None and v is not None:
                acc[k][i] += (v, 1.0)
    return {k: [float(a / b) if b else None for a, b in acc[k]] for k in keys}


def run_summary(rows: list[dict[str, Any]], windows: int = 8, frames: int | None = None,
                setting: int = 0) -> dict[str, Any]:
    """What a sparse-reward run did, from its metrics rows (all seeds of sweep setting ``setting``
    together): frames
    per seed, goal reaches (``train/success`` x ``train/episodes`` summed) over all training episodes,
    in ``windows`` equal spans of frames and per seed, the mean distinct states per finished episode
    (the bonus's ``*/distinct_states``, weighted by episodes) in the first, fourth ("middle") and
    last sixth of the frames, and each seed's last evaluation success on training and held-out levels.
    ``frames`` fixes the span (rows past it are dropped) so that runs of different lengths are
    counted in the same windows; by default it is the run's own last ``env_steps``."""
    rows, frames = _span(rows, frames, setting)
    seen = max(r["env_steps"] for r in rows)
    seeds = sorted({r.get("run", 0) for r in rows})
    span = frames / windows
    hits = np.zeros(windows)
    per_seed_hits = {s: 0.0 for s in seeds}
    episodes = 0.0
    dkey = next((k for r in rows[:50] for k in r if k.endswith("/distinct_states")), None)
    dist = np.zeros((3, 2))  # sixths 1 / 4 / 6: (sum of episode-weighted values, episodes)
    last_eval: dict[int, list[Any]] = {s: [None, None] for s in seeds}
    for r in sorted(rows, key=lambda r: r["env_steps"]):
        n = _num(r.get("train/episodes")) or 0.0
        episodes += n
        succ = _num(r.get("train/success"))
        if n and succ is not None:
            hits[min(int((r["env_steps"] - 1) // span), windows - 1)] += succ * n
            per_seed_hits[r.get("run", 0)] += succ * n
        d = _num(r.get(dkey)) if dkey else None
        sixth = _sixth(r["env_steps"], frames)
        if d is not None and n and sixth is not None:
            dist[sixth] += (d * n, n)
        for i, k in enumerate(("eval_train/success", "eval_test/success")):
            v = _num(r.get(k))
            if v is not None:
                last_eval[r.get("run", 0)][i] = v
    return {"frames_per_seed": int(seen), "seeds": len(seeds), "successes": int(round(hits.sum())),
            "episodes": int(round(episodes)), "per_window": [int(round(h)) for h in hits],
            "per_seed": [int(round(per_seed_hits[s])) for s in seeds],
            "distinct_states": [float(a / b) if b else None for a, b in dist], "last_eval": list(last_eval.values())}


def _resolve_metrics(keys: Sequence[str], cfg: dict[str, Any], params: dict[str, Any] | None = None) -> list[str]:
    """``keys`` with a leading ``bonus/`` replaced by the bonus name of the run of config ``cfg`` (the prefix
    its intrinsic reward logs under: ``ride/``, ``count/``, ...), so one column serves runs of different
    bonuses; where the program holds several (``ride+icm``), the one the setting (swept ``params``) learns from."""
    if not any(k.startswith("bonus/") for k in keys):
        return list(keys)
    bonus = picked_bonus(cfg.get("bonus", "none"), cfg.get("coefs", {}), params) or "none"
    return [f"{bonus}/{k[len('bonus/'):]}" if k.startswith("bonus/") else k for k in keys]


def _short(values: np.ndarray) -> list:
    """``values`` as a list with floats to 6 significant digits: the curves are means of float32 metrics, and the
    digits beyond made ``curves.json`` files 3x larger (results folders travel to the GPU machine, 64 MiB at most)."""
    if not np.issubdtype(np.asarray(values).dtype, np.floating):
        return np.asarray(values).tolist()
    return [float(f"{v:.6g}") for v in np.asarray(values).tolist()]


def _settings(rows: list[dict[str, Any]]) -> dict[int, dict[str, Any]]:
    """``{setting: its swept values}`` of a directory's rows, in setting order (``{0: {}}`` for a plain run)."""
    out: dict[int, dict[str, Any]] = {}
    for r in rows:
        out.setdefault(int(r.get("setting", 0)), r.get("params") or {})
    return dict(sorted(out.items()))


def _params_label(label: str, params: dict[str, Any], bonus: str = "none") -> str:
    """``label [lr=0.0003, ent_coef=0.01]``: a sweep setting named by its swept values (a swept
    ``coefs.bonus_pick`` of a several-bonus program by the bonus it picks)."""
    from jaxrl_gen.report import params_label

    return f"{label} [{params_label(params, bonus)}]"


def _setting_label(series: dict[str, Any], g: Any) -> str:
    """The label of setting ``g`` of one curves series: its swept values, or its index where none were logged."""
    params = series.get("settings", {}).get(g)
    return _params_label(series["label"], params, series.get("bonus", "none")) if params else f"{series['label']} [setting {g}]"


def summary_markdown(run_dirs: Sequence[str | Path], labels: Sequence[str] | None = None, windows: int = 8,
                     frames: int | None = None, metrics: Sequence[str] = ()) -> str:
    """A markdown table of :func:`run_summary` per run directory (``frames``: a common span; one row
    per setting, labelled with its swept values, where a directory holds a sweep), with
    one more column per key of ``metrics``: its :func:`sixth_means` (``bonus/...`` names the run's
    own bonus metric; a key that no run logged is an error that lists the logged keys)."""
    dirs = _expand_sweeps(run_dirs)
    if labels is not None and len(labels) != len(dirs):
        raise ValueError(f"{len(labels)} labels for {len(dirs)} run directories")
    head = "".join(f" {k}, sixths 1 / 4 / 6 |" for k in metrics)
    lines = ["| run | frames per seed | successes / training episodes (all seeds) | successes per "
             f"1/{windows} of the frames | per seed | distinct states per episode, sixths 1 / 4 / 6 "
             "(episode-weighted) | last eval success, train / held-out levels (per seed) |" + head,
             "|---|---:|---|---|---|---|---|" + "---|" * len(metrics)]
    found, logged = {k: False for k in metrics}, set()
    for i, (d, name) in enumerate(dirs):
        rows = _metrics(d)
        logged |= {k for r in rows[:50] for k in r}
        settings = _settings(rows)
        base = labels[i] if labels else name
        # the run's config, read once and only where a column (bonus/KEY) or a label (a swept pick) needs it
        needs_cfg = any(k.startswith("bonus/") for k in metrics) or any("coefs.bonus_pick" in p for p in settings.values())
        cfg = _read_json(d / "config.json").get("config", {}) if needs_cfg else {}
        bonus = cfg.get("bonus", "none")
        for g, params in settings.items():
            keys = _resolve_metrics(metrics, cfg, params)
            s = run_summary(rows, windows, frames, g)
            lab = _params_label(base, params, bonus) if len(settings) > 1 else base
            dist = " / ".join("—" if v is None else f"{v:.0f}" for v in s["distinct_states"])
            ev = ", ".join("/".join("—" if v is None else f"{v:.2f}" for v in e) for e in s["last_eval"])
            means = sixth_means(rows, keys, frames, g)
            extra = ""
            for k, rk in zip(metrics, keys):
                found[k] |= any(v is not None for v in means[rk])
                extra += " " + " / ".join("—" if v is None else f"{v:.3g}" for v in means[rk]) + " |"
            lines.append(f"| {lab} | {s['frames_per_seed'] / 1e6:.2f}M | {s['successes']:,} / {s['episodes']:,} | "
                         f"{', '.join(map(str, s['per_window']))} | {', '.join(map(str, s['per_seed']))} | {dist} | "
                         f"{ev} |" + extra)
    missing = [k for k, ok in found.items() if not ok]
    if missing:
        raise ValueError(f"no run logged {', '.join(missing)}; logged keys: {', '.join(sorted(logged))} "
                         "(bonus/KEY names each run's own bonus prefix)")
    return "\n".join(lines) + "\n"


def _smoothing(smooth: int, episodes: int) -> str:
    if episodes > 0:
        return f"each seed's rolling mean over its last {episodes} episodes"
    return f"each seed smoothed over {smooth} logs"


def frames_to_markdown(series: list[dict[str, Any]], metric: str, threshold: float, smooth: int,
                       episodes: int = 0) -> str:
    """A table of :func:`frames_to` per run directory (and setting)."""
    lines = [f"Frames per run until `{metric}` ({_smoothing(smooth, episodes)}) first reaches "
             f"{threshold:g}; mean over the seeds that reached it. Lowest after: each seed's lowest value from "
             "then on (at frames).", "",
             "| run | env | seeds reached | frames to threshold (mean) | per seed | final value (mean ± std) "
             "| lowest after, per seed |",
             "|---|---|---|---:|---|---|---|"]
    for s in series:
        for g, t in s["frames_to"].items():
            hit = [f for f in t["frames"].values() if f is not None]
            mean = f"{np.mean(hit):,.0f}" if hit else "never"
            per = ", ".join("—" if f is None else f"{f:,}" for f in t["frames"].values())
            fin = np.array(list(t["final"].values()))
            lab = s["label"] if len(s["frames_to"]) == 1 else _setting_label(s, g)
            low = ", ".join("—" if v is None else f"{v[0]:.2f} ({v[1] / 1e6:.2f}M)" for v in t["lowest"].values())
            lines.append(f"| {lab} | {s['env']} | {t['reached']}/{t['runs']} | {mean} | {per} | "
                         f"{fin.mean():.3f} ± {fin.std():.3f} | {low} |")
    return "\n".join(lines) + "\n"


def learning_curves(run_dirs: Sequence[str | Path], out: str | Path, metric: str = "train/success",
                    labels: Sequence[str] | None = None, smooth: int = 1,
                    threshold: float | None = None, episodes: int = 0) -> dict[str, Any]:
    """Plot ``metric`` (and ``<bonus>/distinct_states`` where logged) of several run directories;
    see the module docstring. With ``threshold``, also write ``frames_to.md``: frames per seed until
    the metric first reaches it. Returns ``{"path", "json", "series"}`` (and ``"table"``)."""
    run_dirs = [d for d, _ in _expand_sweeps(run_dirs)]
    if labels is not None and len(labels) != len(run_dirs):
        raise ValueError(f"--labels: {len(labels)} labels for {len(run_dirs)} run directories")
    series = []
    for i, d in enumerate(run_dirs):
        d = Path(d)
        c = _read_json(d / "config.json")["config"]
        rows = _metrics(d)
        bonus, algo = c.get("bonus", "none"), c.get("algo", "?")
        base = labels[i] if labels else f"{bonus} ({algo})"
        panels = {"metric": seed_curves(rows, metric, smooth, episodes)}
        if threshold is not None:
            panels["frames_to"] = frames_to(rows, metric, threshold, smooth, episodes)
        if bonus != "none":  # every module of a program counts the same states; the first one's metric
            panels["distinct"] = seed_curves(rows, f"{bonus_parts(bonus)[0]}/distinct_states", smooth, episodes)
        series.append({"dir": str(d), "label": base, "bonus": bonus, "algo": algo, "env": c.get("env"),
                       "settings": _settings(rows), **panels})
    seen_labels = [s["label"] for s in series]
    for s in series:  # the same method twice: tell the directories apart
        if seen_labels.count(s["label"]) > 1 and not labels:
            s["label"] = f"{s['label']} {Path(s['dir']).name}"
    if not any(s["metric"] for s in series):
        raise ValueError(f"metric {metric!r} is in none of the runs' metrics.jsonl")
    has_distinct = any(s.get("distinct") for s in series)
    plt = _plt()
    n_pan = 2 if has_distinct else 1
    fig, axes = plt.subplots(1, n_pan, figsize=(5.6 * n_pan, 4.0), squeeze=False)
    colours: dict[tuple[int, Any], str] = {}  # one colour per (directory, setting), the same in both panels
    for s_i, s in enumerate(series):
        for ax, key, name in zip(axes[0], ("metric", "distinct"), (metric, "distinct states per episode")):
            for g, cur in (s.get(key) or {}).items():
                if len(cur["x"]) == 0:
                    continue
                colour = colours.setdefault((s_i, g), f"C{len(colours) % 10}")
                lab = s["label"] if len(s[key]) == 1 else _setting_label(s, g)
                marker = "o" if len(cur["x"]) < 30 else None
                ax.plot(cur["x"], cur["mean"], color=colour, label=lab, marker=marker, ms=3)
                ax.fill_between(cur["x"], cur["mean"] - cur["std"], cur["mean"] + cur["std"], color=colour, alpha=0.2)
    envs = sorted({str(s["env"]) for s in series})
    seeds = sorted({int(cur["n"].max()) for s in series for cur in s["metric"].values() if len(cur["n"])})
    for ax, name, title in zip(axes[0], (metric, "distinct states per episode"), (metric, "<bonus>/distinct_states")):
        ax.set_xlabel("environment frames per run")
        ax.set_ylabel(name)
        ax.set_title(title, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{', '.join(envs)}: mean ± std over seeds (n = {'/'.join(map(str, seeds))})"
                 + (f", {_smoothing(smooth, episodes)}" if smooth > 1 or episodes > 0 else ""), fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "curves.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    tolist = lambda panel: {str(g): {k: _short(v) for k, v in cur.items()} for g, cur in (panel or {}).items()}
    data = [{**{k: s[k] for k in ("dir", "label", "bonus", "algo", "env")}, "metric": tolist(s["metric"]),
             "distinct_states": tolist(s.get("distinct"))} for s in series]
    if threshold is not None:
        for d, s in zip(data, series):
            d["frames_to"] = {str(g): t for g, t in s["frames_to"].items()}
    (out / "curves.json").write_text(json.dumps({"metric": metric, "smooth": smooth, "episodes": episodes,
                                                 "threshold": threshold,
                                                 "runs": data}, separators=(",", ":")))
    res = {"path": str(path), "json": str(out / "curves.json"), "series": series}
    if threshold is not None:
        res["table"] = str(out / "frames_to.md")
        (out / "frames_to.md").write_text(frames_to_markdown(series, metric, threshold, smooth, episodes))
    return res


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


def _curves_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m jaxrl_gen.analysis.exploration curves",
                                description="Learning curves (mean ± std over seeds) of several run directories.")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--out", default=".", help="output directory for curves.png / curves.json")
    p.add_argument("--metric", default="train/success")
    p.add_argument("--smooth", type=int, default=1, help="moving average over the last K logged values per seed")
    p.add_argument("--episodes", type=int, default=0,
                   help="instead of --smooth: rolling mean over each seed's last E finished episodes (the "
                        "thesis uses 100), weighting each log by its train/episodes; earlier points are dropped")
    p.add_argument("--labels", nargs="+", help="one label per run directory (default: bonus (algo))")
    p.add_argument("--threshold", type=float, help="also write frames_to.md: frames until the metric reaches this")
    return p


def _summary_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m jaxrl_gen.analysis.exploration summary",
                                description="A markdown table of goal reaches, distinct states and evaluations "
                                            "per run directory.")
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.add_argument("--labels", nargs="+", help="one label per run directory (default: its name)")
    p.add_argument("--windows", type=int, default=8, help="equal spans of frames to count successes in")
    p.add_argument("--frames", type=int, help="count every run over its first FRAMES frames per seed (the same "
                                              "windows for runs of different lengths; default: each run's own)")
    p.add_argument("--metrics", nargs="+", default=[], metavar="KEY",
                   help="also the mean of each metric in sixths 1, 4 and 6 of the frames (e.g. loss/entropy, "
                        "bonus_norm/return_std; bonus/reward_left is the run's own bonus's reward_left)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if argv and argv[0] == "summary":
            a = _summary_parser().parse_args(argv[1:])
            print(summary_markdown(a.run_dirs, a.labels, max(1, a.windows), a.frames, a.metrics), end="")
            return 0
        if argv and argv[0] == "curves":
            a = _curves_parser().parse_args(argv[1:])
            res = learning_curves(a.run_dirs, a.out, a.metric, a.labels, max(1, a.smooth), a.threshold,
                                  max(0, a.episodes))
            print(f"wrote {res['path']} and {res['json']}" + (f" and {res['table']}" if "table" in res else ""))
            return 0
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
