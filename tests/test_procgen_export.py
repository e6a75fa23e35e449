"""Recording and exporting episodes (PNG, PNG strip, GIF, MP4)."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from jaxrl_gen.envs.procgen import Maze, export, make_theme, solver


def test_record_a_solved_episode_and_export_it(tmp_path):
    env = Maze("easy")
    params = env.default_params
    _, state = env.reset_to_level(1, params)
    path = solver.bfs_path(np.asarray(state.free), tuple(np.asarray(state.pos)), tuple(np.asarray(state.goal)))
    actions = solver.path_actions(path) + [1, 1]  # two steps past the end repeat the final frame
    frames, rewards = export.record(env, params, 1, actions, size=96, theme=make_theme(3, 2))
    assert frames.shape == (len(actions) + 1, 96, 96, 3) and frames.dtype == np.uint8
    assert len(actions) > 6
    assert rewards.tolist() == [0.0] * (len(actions) - 3) + [10.0, 0.0, 0.0]
    assert np.array_equal(frames[-1], frames[-3]) and not np.array_equal(frames[0], frames[1])

    gif = export.save_gif(frames, tmp_path / "ep.gif", hold_last=2)
    with Image.open(gif) as im:
        # Pillow merges identical consecutive frames: one per move, plus the first
        assert im.n_frames == len(actions) - 2 + 1
    strip = export.save_strip(frames, tmp_path / "strip.png", every=4, pad=2)
    with Image.open(strip) as im:
        n = len(frames[::4]) + (1 if (len(frames) - 1) % 4 else 0)
        assert im.size == (n * 98 + 2, 100)


@pytest.mark.filterwarnings("ignore:os.fork")  # ffmpeg runs as a subprocess (fork + exec)
def test_mp4_export(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    frames = np.zeros((6, 64, 64, 3), np.uint8)
    frames[:, :, :, 0] = np.arange(6)[:, None, None] * 40
    path = export.save_mp4(frames, tmp_path / "ep.mp4", fps=5)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    assert tuple(meta["size"]) == (64, 64)
    decoded = [np.frombuffer(f, np.uint8).reshape(64, 64, 3) for f in reader]
    assert len(decoded) == 6 and abs(int(decoded[-1][..., 0].mean()) - 200) < 12
