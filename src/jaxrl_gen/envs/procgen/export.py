"""Episodes as pictures for people: record frames (optionally at a larger resolution) and write
PNGs, PNG strips, image grids and GIFs (Pillow), and MP4s (needs the optional ``imageio-ffmpeg``)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl_gen.envs.procgen.base import ProcgenGame, ProcgenParams
from jaxrl_gen.envs.procgen.themes import Theme


def record(env: ProcgenGame, params: ProcgenParams, level: int, actions: Sequence[int], size: int = 64,
           theme: Theme | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Play ``actions`` from the start of ``level``; returns ``(frames, rewards)``.

    ``frames`` is ``(len(actions) + 1, size, size, 3)`` uint8, the initial frame first, drawn under
    ``theme`` (default: the level's own). The episode is one jitted ``lax.scan``; steps after the
    episode ends repeat the final frame.
    """
    acts = jnp.asarray(list(actions), jnp.int32)

    @jax.jit
    def run(level, acts):
        _, state = env.reset_to_level(level, params)
        th = state.theme if theme is None else theme

        def body(carry, a):
            state, done = carry
            _, nxt, r, term, trunc, _ = env.step(jax.random.PRNGKey(0), state, a, params)
            nxt = jax.tree_util.tree_map(lambda x, y: jnp.where(done, x, y), state, nxt)
            r = jnp.where(done, 0.0, r)
            return (nxt, done | term | trunc), (env.render(nxt, th, size), r)

        (_, _), (frames, rewards) = jax.lax.scan(body, (state, jnp.bool_(False)), acts)
        return jnp.concatenate([env.render(state, th, size)[None], frames]), rewards

    frames, rewards = run(jnp.int32(level), acts)
    return np.asarray(frames), np.asarray(rewards)


def grid(images: Sequence[np.ndarray] | np.ndarray, cols: int, pad: int = 2, fill: int = 255) -> np.ndarray:
    """Tile equally sized HxWx3 images into rows of ``cols`` with ``pad`` px gaps."""
    images = [np.asarray(i) for i in images]
    h, w = images[0].shape[:2]
    rows = -(-len(images) // cols)
    out = np.full((rows * (h + pad) + pad, cols * (w + pad) + pad, 3), fill, np.uint8)
    for k, img in enumerate(images):
        r, c = divmod(k, cols)
        out[pad + r * (h + pad): pad + r * (h + pad) + h, pad + c * (w + pad): pad + c * (w + pad) + w] = img
    return out


def save_png(image: np.ndarray, path: str | Path) -> Path:
    """Write one uint8 RGB image."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.asarray(image, np.uint8)).save(path, optimize=True)
    return path


def save_strip(frames: Sequence[np.ndarray] | np.ndarray, path: str | Path, every: int = 1, pad: int = 2) -> Path:
    """Frames side by side (every ``every``-th, always including the last) in one PNG."""
    frames = list(frames)
    picked = frames[::every]
    if (len(frames) - 1) % every:
        picked.append(frames[-1])
    return save_png(grid(picked, cols=len(picked), pad=pad), path)


def save_gif(frames: Sequence[np.ndarray] | np.ndarray, path: str | Path, fps: int = 8, hold_last: int = 4) -> Path:
    """An animated GIF of the frames (the last one held ``hold_last`` extra frames)."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = [np.asarray(f, np.uint8) for f in frames]
    frames += [frames[-1]] * hold_last
    imgs = [Image.fromarray(f) for f in frames]
    imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(1000 / fps), loop=0, optimize=True)
    return path


def save_mp4(frames: Sequence[np.ndarray] | np.ndarray, path: str | Path, fps: int = 15) -> Path:
    """An H.264 MP4 of the frames (needs ``pip install imageio-ffmpeg``; frame sides are padded
    to even sizes as the codec requires)."""
    try:
        import imageio_ffmpeg
    except ImportError as e:  # an optional dependency, so say how to get it
        raise ImportError("save_mp4 needs imageio-ffmpeg: pip install imageio-ffmpeg (or use save_gif)") from e
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames = np.asarray(frames, np.uint8)
    h, w = frames.shape[1] + frames.shape[1] % 2, frames.shape[2] + frames.shape[2] % 2
    frames = np.pad(frames, ((0, 0), (0, h - frames.shape[1]), (0, w - frames.shape[2]), (0, 0)))
    writer = imageio_ffmpeg.write_frames(str(path), (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                         macro_block_size=1, quality=8)
    writer.send(None)
    for f in frames:
        writer.send(np.ascontiguousarray(f))
    writer.close()
    return path
