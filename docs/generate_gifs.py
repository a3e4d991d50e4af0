"""Render one episode of each task's paper expert to an animated GIF for the docs.

Run from the repository root (needs the ``render`` extra and Pillow)::

    python docs/generate_gifs.py            # every registered task -> docs/_static/gifs/<Name>-vK.gif
    python docs/generate_gifs.py --env NIntegrator-v0

The frames are the env's own ``render()`` in ``render_mode="rgb_array"``, from the reset seed
``--seed``; the episode runs to its time limit. Every ``--stride``-th frame is kept and scaled to
``--size`` pixels, and the GIF plays in real time.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
from PIL import Image

import fts_gym
from fts_gym.envs.registry import TaskRecord, get_task, tasks

OUT = Path(__file__).resolve().parent / "_static" / "gifs"


def expert_frames(record: TaskRecord, seed: int, stride: int) -> tuple[list[np.ndarray], float]:
    """Every ``stride``-th frame of one expert episode from reset seed ``seed``, and the env's ``dt``."""
    env = gym.make(record.id, render_mode="rgb_array")
    try:
        expert = fts_gym.make_expert(env)
        obs, _ = env.reset(seed=seed)
        frames = [env.render()]
        step = 0
        done = False
        while not done:
            action, _ = expert.predict(obs, deterministic=True)
            obs, _, terminated, truncated, _ = env.step(action)
            done = terminated or truncated
            step += 1
            if step % stride == 0 or done:
                frames.append(env.render())
        return [f for f in frames if f is not None], float(env.unwrapped.dt)
    finally:
        env.close()


def write_gif(frames: Sequence[np.ndarray], path: Path, frame_seconds: float, size: int) -> Path:
    """``frames`` as a looping GIF of ``size`` x ``size`` pixels, one shared palette, ``frame_seconds`` each."""
    images = [Image.fromarray(f).resize((size, size), Image.Resampling.LANCZOS) for f in frames]
    palette = images[len(images) // 2].quantize(colors=64, method=Image.Quantize.MEDIANCUT)
    quantized = [im.quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    path.parent.mkdir(parents=True, exist_ok=True)
    quantized[0].save(
        path,
        save_all=True,
        append_images=quantized[1:],
        duration=max(20, round(1000 * frame_seconds)),
        loop=0,
        optimize=True,
    )
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--env", nargs="*", default=None, help="task ids or short names (default: every task)"
    )
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the episode (default 0)")
    parser.add_argument("--stride", type=int, default=2, help="keep every N-th frame (default 2)")
    parser.add_argument("--size", type=int, default=320, help="GIF side in pixels (default 320)")
    parser.add_argument("--out", type=Path, default=OUT, help=f"output folder (default {OUT.name})")
    args = parser.parse_args(argv)
    records = [get_task(e) for e in args.env] if args.env else list(tasks())
    for record in records:
        frames, dt = expert_frames(record, args.seed, args.stride)
        path = write_gif(frames, args.out / f"{record.short_name}.gif", dt * args.stride, args.size)
        print(f"{record.id}: {len(frames)} frames -> {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
