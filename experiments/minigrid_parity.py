"""Parity of the JAX MiniGrid tasks with Farama ``minigrid``: dynamics, generators and renders.

    python experiments/minigrid_parity.py                 # full run (>= 1000 episodes per family)
    python experiments/minigrid_parity.py --quick         # a smoke run

Writes ``experiments/results/minigrid_parity.md``, ``minigrid_parity.json``, a path-length figure
and PNGs of rendered levels (ours next to Farama's) into ``experiments/results/minigrid/``.

1. Dynamics: Farama levels copied into our state, random actions played in both to the end of the
   episode, every step compared (image, direction, reward, terminated, truncated, carried object,
   agent position; the whole grid every 16 steps and at the end). Half of the episodes start with
   the agent moved in front of a door, box, ball or key (or of a locked door holding its key).
2. Generators: ``--seeds`` levels of every task from each implementation; the statistics of the two
   samples are compared (means with a z-score, KS test on path lengths and room sizes).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy import stats as sps

from jaxrl_gen.envs import registry
from jaxrl_gen.envs.minigrid.analysis import level_stats
from jaxrl_gen.envs.minigrid.farama import grid_codes, make_farama, state_from_farama, target_code
from jaxrl_gen.envs.minigrid.parity import ParityReport, run_parity
from jaxrl_gen.envs.minigrid.render import render_full

FAMILIES = {
    "MultiRoom": ["MultiRoom-N2-S4", "MultiRoom-N4-S5", "MultiRoom-N6", "MultiRoom-N7-S4", "MultiRoom-N7-S8",
                  "MultiRoom-N10-S4", "MultiRoom-N10-S6", "MultiRoom-N10-S10", "MultiRoom-N12-S10"],
    "NoisyTV": ["MultiRoomNoisyTV-N7-S4"],
    "KeyCorridor": ["KeyCorridorS3R1", "KeyCorridorS3R2", "KeyCorridorS3R3", "KeyCorridorS4R3", "KeyCorridorS5R3",
                    "KeyCorridorS6R3"],
    "ObstructedMaze": [f"ObstructedMaze-{v}" for v in ("1Dl", "1Dlh", "1Dlhb", "2Dl", "2Dlh", "2Dlhb", "1Q", "2Q", "Full")],
}
STATS = ["doors", "doors_closed", "doors_locked", "keys", "balls", "boxes", "boxes_with_key", "walls",
         "path_length", "solvable", "door_color_red", "door_color_blue", "agent_dir"]


def parity(episodes: int, seed0: int) -> dict[str, dict]:
    out = {}
    for fam, tasks in FAMILIES.items():
        rep, per, t0 = ParityReport(), {}, time.time()
        n = -(-episodes // len(tasks))
        for task in tasks:
            r = run_parity(task, n, seed0=seed0)
            per[task] = {"episodes": r.episodes, "steps": r.steps, "mismatches": r.mismatches}
            rep.merge(r)
        out[fam] = {"episodes": rep.episodes, "steps": rep.steps, "mismatches": rep.mismatches,
                    "first_mismatch": rep.first_mismatch, "events": dict(sorted(rep.events.items())),
                    "tasks": per, "seconds": round(time.time() - t0, 1)}
        print(f"[parity] {fam}: {rep.episodes} episodes, {rep.steps} steps, {rep.mismatches} mismatches", flush=True)
    return out


def _ours(task: str, n: int, seed0: int) -> tuple[list[dict], dict | None, list]:
    env, params = registry.make(task)
    levels = jnp.arange(seed0, seed0 + n)
    _, st = jax.jit(jax.vmap(lambda lv: env.reset_to_level(lv, params)))(levels)
    st = jax.device_get(st)
    rows = [level_stats(st.grid[i], tuple(st.pos[i]), int(st.target[i])) | {"agent_dir": int(st.dir[i])} for i in range(n)]
    rooms = None
    if hasattr(env, "rooms"):
        ch = jax.device_get(jax.jit(jax.vmap(env.rooms))(levels))
        rooms = {"count": ch["count"].tolist(), "w": ch["size"][..., 0].ravel().tolist(), "h": ch["size"][..., 1].ravel().tolist()}
    states = [jax.tree_util.tree_map(lambda x, i=i: x[i], st) for i in range(3)]
    return rows, rooms, states


def _farama(task: str, n: int, seed0: int) -> tuple[list[dict], dict | None, list]:
    f = make_farama(task)
    rows, counts, ws, hs, states = [], [], [], [], []
    for seed in range(seed0, seed0 + n):
        f.reset(seed=seed)
        u = f.unwrapped
        rows.append(level_stats(grid_codes(u), tuple(int(v) for v in u.agent_pos), target_code(u)) | {"agent_dir": int(u.agent_dir)})
        if hasattr(u, "rooms"):
            counts.append(len(u.rooms))
            ws += [r.size[0] for r in u.rooms]
            hs += [r.size[1] for r in u.rooms]
        if len(states) < 3:
            states.append(state_from_farama(u, seed))
    rooms = {"count": counts, "w": ws, "h": hs} if counts else None
    return rows, rooms, states


def generators(n: int, seed0: int, figdir: Path) -> dict[str, dict]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out, renders = {}, {}
    tasks = [t for ts in FAMILIES.values() for t in ts]
    rows = -(-len(tasks) // 6)
    fig, axes = plt.subplots(rows, 6, figsize=(20, 3 * rows))
    for ax, task in zip(axes.ravel(), tasks):
        t0 = time.time()
        ours, our_rooms, our_states = _ours(task, n, seed0)
        ref, ref_rooms, ref_states = _farama(task, n, seed0)
        renders[task] = (our_states, ref_states)
        res = {}
        for k in STATS:
            a, b = np.array([o[k] for o in ours], float), np.array([o[k] for o in ref], float)
            se = np.sqrt(a.var() / n + b.var() / n)
            res[k] = {"ours": [a.mean(), a.std()], "farama": [b.mean(), b.std()],
                      "z": 0.0 if se == 0 else float((a.mean() - b.mean()) / se)}
        pa = np.array([o["path_length"] for o in ours])
        pb = np.array([o["path_length"] for o in ref])
        res["path_length"]["ks_p"] = float(sps.ks_2samp(pa, pb).pvalue)
        if our_rooms:
            res["rooms"] = {"ours": float(np.mean(our_rooms["count"])), "farama": float(np.mean(ref_rooms["count"]))}
            ours_sz = np.array(our_rooms["w"] + our_rooms["h"])
            ref_sz = np.array(ref_rooms["w"] + ref_rooms["h"])
            res["room_side"] = {"ours": [ours_sz.mean(), ours_sz.std()], "farama": [ref_sz.mean(), ref_sz.std()],
                                "ks_p": float(sps.ks_2samp(ours_sz, ref_sz).pvalue)}
        res["seconds"] = round(time.time() - t0, 1)
        out[task] = res
        bins = np.arange(min(pa.min(), pb.min()), max(pa.max(), pb.max()) + 2) - 0.5
        ax.hist(pa, bins, alpha=0.5, density=True, label="ours (JAX)")
        ax.hist(pb, bins, alpha=0.5, density=True, label="Farama")
        ax.set_title(f"{task}\nKS p={res['path_length']['ks_p']:.2f}", fontsize=9)
        print(f"[generators] {task}: {res['seconds']} s", flush=True)
    for ax in axes.ravel()[len(tasks):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"BFS-optimal path length (agent -> goal/target, doors and objects passable), {n} levels each")
    fig.tight_layout()
    fig.savefig(figdir / "path_lengths.png", dpi=80)
    plt.close(fig)
    _render_pngs(renders, figdir)
    return out


def _render_pngs(renders: dict, figdir: Path) -> None:
    import matplotlib.pyplot as plt

    for task in ("MultiRoom-N12-S10", "MultiRoomNoisyTV-N7-S4", "KeyCorridorS3R3", "KeyCorridorS6R3",
                 "ObstructedMaze-2Dlh", "ObstructedMaze-Full"):
        ours, ref = renders[task]
        fig, axes = plt.subplots(1, 4, figsize=(16, 4.4))
        for ax, (who, st) in zip(axes, [("ours", ours[0]), ("ours", ours[1]), ("Farama", ref[0]), ("Farama", ref[1])]):
            ax.imshow(np.asarray(render_full(st, 16)))
            ax.set_title(f"{who}: level {int(st.level)}", fontsize=10)
            ax.axis("off")
        fig.suptitle(f"{task}: our generator (left) and Farama's (right), rendered by our JAX renderer "
                     "(pixel-identical to Farama's on the same state)", fontsize=10)
        fig.tight_layout()
        fig.savefig(figdir / f"levels_{task}.png", dpi=80)
        plt.close(fig)


def _fmt(v):
    return f"{v[0]:.3f} ± {v[1]:.3f}" if isinstance(v, list) else f"{v:.3f}"


def write_report(path: Path, par: dict, gen: dict, args) -> None:
    lines = ["# MiniGrid parity: JAX tasks vs Farama `minigrid` 3.3.0", "",
             f"Command: `python experiments/minigrid_parity.py --episodes {args.episodes} --seeds {args.seeds} "
             f"--seed0 {args.seed0}`; written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.", ""]
    if par:
        lines += ["## 1. Step-by-step dynamics on copied levels", "",
                  "Each episode: Farama generates level `seed`, the level is copied into our state, a random action "
                  "sequence is played in both until Farama's episode ends; image, direction, reward, terminated, "
                  "truncated, carried object and agent position are compared at every step, the whole grid "
                  "every 16 steps and at the end. Half the episodes start with the agent moved in front of a "
                  "door/box/ball/key, or in front of a locked door holding its key.", "",
                  "| family | episodes | steps | mismatches | unlocks | boxes opened | ball pickups | successes | NoisyTV recolours |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for fam, r in par.items():
            ev = r["events"]
            lines.append(f"| {fam} | {r['episodes']} | {r['steps']} | {r['mismatches']} | {ev.get('unlock', 0)} | "
                         f"{ev.get('box_opened_key', 0) + ev.get('box_opened_empty', 0)} | {ev.get('pickup_ball', 0)} | "
                         f"{ev.get('success', 0)} | {ev.get('noisy_tv_recolour', 0) + ev.get('noisy_tv_recolour_carried', 0)} |")
        lines += ["", "Events per family (counts over all steps):", ""]
        for fam, r in par.items():
            lines.append(f"- **{fam}**: " + ", ".join(f"{k} {v}" for k, v in r["events"].items()))
            if r["first_mismatch"]:
                lines.append(f"  - first mismatch: {r['first_mismatch']}")
        lines += ["", "Protocol note: when an episode succeeds on its very last step, Farama reports "
                  "`terminated=truncated=True`; our core protocol reports `truncated` only when not terminated, "
                  "so the comparison uses `truncated and not terminated` (counted as `terminated_at_max_steps`).", ""]
    if gen:
        lines += ["## 2. Generator statistics", "",
                  f"{args.seeds} levels per task from each implementation (ours: level seeds {args.seed0}...; "
                  "Farama: `reset(seed=...)` with the same numbers — the RNGs differ, so the levels differ and only "
                  "distributions can agree). Mean ± std; z = difference of means over its standard error "
                  "(|z| > 3 flagged); KS p-value for the path-length distributions.", "",
                  "| task | doors ours / Farama | locked | keys | balls | boxes | path length ours / Farama (KS p) | "
                  "solvable ours / Farama | rooms | room side ours / Farama (KS p) | max abs z (stat) |",
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for task, r in gen.items():
            zs = {k: abs(r[k]["z"]) for k in STATS if k != "solvable"}
            kmax = max(zs, key=zs.get)
            rm = f"{r['rooms']['ours']:.2f} / {r['rooms']['farama']:.2f}" if "rooms" in r else "—"
            rs = (f"{r['room_side']['ours'][0]:.2f} / {r['room_side']['farama'][0]:.2f} ({r['room_side']['ks_p']:.2f})"
                  if "room_side" in r else "—")
            g = lambda k, r=r: f"{r[k]['ours'][0]:.2f} / {r[k]['farama'][0]:.2f}"
            flag = " ⚠" if zs[kmax] > 3 else ""
            lines.append(f"| {task} | {g('doors')} | {g('doors_locked')} | {g('keys')} | {g('balls')} | {g('boxes')} | "
                         f"{g('path_length')} ({r['path_length']['ks_p']:.2f}) | {g('solvable')} | {rm} | {rs} | "
                         f"{zs[kmax]:.1f} ({kmax}){flag} |")
        lines += ["", "Path-length histograms: `minigrid/path_lengths.png`; rendered levels: `minigrid/levels_*.png`.", ""]
        om = [(t, r) for t, r in gen.items() if t.startswith("ObstructedMaze") and r["boxes"]["ours"][0] > r["boxes"]["farama"][0]]
        if om:
            lines += ["### The flagged rows: ObstructedMaze v0's ball-over-box clash", "",
                      "In Farama's v0 generator the blocking ball of a side room's second locked door is written "
                      "over whatever lies in front of that door, and that is sometimes the box (with the key) of the "
                      "first door. Our generator keeps that cell free when it places the first box, so every level "
                      "keeps all its keys. Everything else about these tasks matches (door counts and colours, "
                      "balls, path lengths).", "",
                      "| task | boxes lost per level in Farama | Farama levels unsolvable | ours unsolvable |", "|---|---|---|---|"]
            for t, r in om:
                lost = r["boxes"]["ours"][0] - r["boxes"]["farama"][0]
                lines.append(f"| {t} | {lost:.3f} | {1 - r['solvable']['farama'][0]:.1%} | {1 - r['solvable']['ours'][0]:.1%} |")
            lines.append("")
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=1000, help="parity episodes per family")
    ap.add_argument("--seeds", type=int, default=1000, help="levels per task for the generator statistics")
    ap.add_argument("--seed0", type=int, default=100_000, help="first seed (use fresh ones for a new check)")
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results")
    ap.add_argument("--skip-parity", action="store_true")
    ap.add_argument("--skip-generators", action="store_true")
    ap.add_argument("--quick", action="store_true", help="20 episodes per family, 50 seeds per task")
    ap.add_argument("--report-only", action="store_true", help="rewrite the Markdown from the saved JSON")
    args = ap.parse_args()
    if args.report_only:
        saved = json.loads((args.out / "minigrid_parity.json").read_text())
        write_report(args.out / "minigrid_parity.md", saved["parity"], saved["generators"], args)
        return
    if args.quick:
        args.episodes, args.seeds = 20, 50
    figdir = args.out / "minigrid"
    figdir.mkdir(parents=True, exist_ok=True)
    par = {} if args.skip_parity else parity(args.episodes, args.seed0)
    gen = {} if args.skip_generators else generators(args.seeds, args.seed0, figdir)
    (args.out / "minigrid_parity.json").write_text(json.dumps({"parity": par, "generators": gen}, indent=1, default=float))
    write_report(args.out / "minigrid_parity.md", par, gen, args)
    print(f"wrote {args.out / 'minigrid_parity.md'}")
    bad = sum(r["mismatches"] for r in par.values())
    raise SystemExit(1 if bad else 0)


if __name__ == "__main__":
    main()
