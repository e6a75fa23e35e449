"""Gallery of the Procgen-style pixel games, written to experiments/results/procgen/.

    python experiments/procgen_gallery.py [--out DIR] [--size 128]

Per game: a grid of levels in their own themes, one state under many themes, one state under
every background (what the DrAC/IDAAC robustness metrics vary), a solved episode as a PNG strip
and a GIF (scripted by BFS over the layout), and the observation itself at 64x64. For LongMaze,
also whole short and long levels next to their (alike) first observations.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.procgen import Heist, LongMaze, Maze, export, make_theme, solver
from jaxrl_gen.envs.procgen import themes as th

OUT = Path(__file__).resolve().parent / "results" / "procgen"


def plan(env, state) -> list[int]:
    if isinstance(env, Heist):
        return solver.heist_plan(np.asarray(state.tiles), tuple(np.asarray(state.pos)), int(state.num_keys))
    path = solver.bfs_path(np.asarray(state.free), tuple(np.asarray(state.pos)), tuple(np.asarray(state.goal)))
    return solver.path_actions(path)


def game_gallery(env, tag: str, out: Path, size: int, levels: int = 8) -> list[Path]:
    params = env.default_params
    reset = jax.jit(env.reset_to_level)
    render = jax.jit(env.render, static_argnames="size")
    written = []
    states = [reset(jnp.int32(i), params)[1] for i in range(levels)]
    written.append(export.save_png(export.grid([render(s, s.theme, size=size) for s in states], cols=4),
                                   out / f"{tag}_levels.png"))
    obs = [reset(jnp.int32(i), params)[0] for i in range(levels)]
    written.append(export.save_png(export.grid(obs, cols=levels), out / f"{tag}_observations_64px.png"))
    # the showcase state: the level with the most open cells (and, in Heist, the most keys)
    score = [int(np.asarray(s.tiles != th.WALL).sum()) + 1000 * int(s.num_keys) if isinstance(env, Heist)
             else int(np.asarray(s.free).sum()) for s in states]
    best = int(np.argmax(score))
    state = states[best]
    looks = [(b, p) for b, p in zip([1, 3, 5, 6, 7, 8, 9, 11], [0, 1, 2, 3, 4, 5, 6, 7])]
    written.append(export.save_png(
        export.grid([render(state, make_theme(b, p), size=size) for b, p in looks], cols=4),
        out / f"{tag}_same_state_themes.png"))
    pal = int(state.theme.palette)
    written.append(export.save_png(
        export.grid([render(state, make_theme(b, pal), size=64) for b in range(th.NUM_BACKGROUNDS)], cols=6),
        out / f"{tag}_same_state_backgrounds.png"))
    actions = plan(env, state)
    frames, rewards = export.record(env, params, best, actions, size=size)
    assert rewards[-1] == 10.0, "the scripted episode must reach the goal"
    written.append(export.save_strip(frames, out / f"{tag}_episode_strip.png", every=max(1, len(frames) // 8)))
    gif_frames = frames if len(frames) <= 80 else frames[:: -(-len(frames) // 80)]
    written.append(export.save_gif(gif_frames, out / f"{tag}_episode.gif", fps=8))
    return written


def longmaze_lengths(out: Path, size: int) -> Path:
    """Short and long levels: whole layouts and first observations."""
    env = LongMaze("easy")
    params = env.default_params
    reset = jax.jit(jax.vmap(env.reset_to_level, in_axes=(0, None)))
    obs, states = reset(jnp.arange(64, dtype=jnp.int32), params)
    lengths = np.asarray(states.length)
    picks = [int(np.argmin(lengths)), int(np.argmax(lengths))]
    overview = jax.jit(env.render_level, static_argnames="cell_px")
    levels = [np.asarray(overview(jax.tree_util.tree_map(lambda x: x[i], states), cell_px=6)) for i in picks]
    width = max(level.shape[1] for level in levels) + 64 + 8
    canvas = np.full((sum(max(level.shape[0], 64) + 4 for level in levels) + 4, width, 3), 255, np.uint8)
    y = 4
    for i, level in zip(picks, levels):
        canvas[y:y + 64, 4:68] = np.asarray(obs[i])
        canvas[y:y + level.shape[0], 72:72 + level.shape[1]] = level
        y += max(level.shape[0], 64) + 4
    return export.save_png(canvas[:y], out / "longmaze_short_vs_long.png")


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument("--size", type=int, default=128, help="render size of the gallery images (obs are 64)")
    args = ap.parse_args(argv)
    written = []
    for env, tag in [(Maze("easy"), "maze_easy"), (Maze("hard"), "maze_hard"), (Maze("memory"), "maze_memory"),
                     (Heist("easy"), "heist_easy"),
                     (Heist("hard"), "heist_hard"), (LongMaze("easy"), "longmaze_easy")]:
        written += game_gallery(env, tag, args.out, args.size)
    written.append(longmaze_lengths(args.out, args.size))
    total = sum(p.stat().st_size for p in written)
    for p in written:
        print(f"{p}  {p.stat().st_size / 1024:.0f} KiB")
    print(f"{len(written)} files, {total / 2**20:.2f} MiB in {args.out}")


if __name__ == "__main__":
    main()
