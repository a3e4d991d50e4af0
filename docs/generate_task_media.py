"""Render each task's paper expert to the docs' animated GIF and figure: one command for every task page's media.

Run from the repository root (needs the ``render`` and ``plot`` extras and Pillow: the ``docs`` extra)::

    python docs/generate_task_media.py              # every registered task
    python docs/generate_task_media.py --missing    # only the tasks without a GIF or a figure yet
    python docs/generate_task_media.py --env NIntegrator-v0

For each task it writes ``docs/_static/gifs/<Name>-vK.gif`` (the frames are the env's own
``render()`` in ``render_mode="rgb_array"`` over one expert episode from the reset seed
``--seed``, run to its time limit; every ``--stride``-th frame is kept and scaled to ``--size``
pixels, and the GIF plays in real time) and ``docs/_static/figures/<Name>-vK-expert.png`` (the same
episode: its first and last rendered frames, and its error norm against time with the goal
tolerance and the time to goal). The task pages of the site (generated from the registry on
every build) show both, so a task registered later gets its page, GIF and figure by running this
command and building the site.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from PIL import Image

import fts_gym
from fts_gym.envs.registry import TaskRecord, get_task, tasks
from fts_gym.evaluation.metrics import time_to_goal

STATIC = Path(__file__).resolve().parent / "_static"
OUT = STATIC / "gifs"
FIGURES = STATIC / "figures"


def expert_episode(
    record: TaskRecord, seed: int, stride: int
) -> tuple[list[np.ndarray], dict[str, list[float]]]:
    """Every ``stride``-th frame of one expert episode from reset seed ``seed`` and its samples (``t``, ``error``)."""
    env = gym.make(record.id, render_mode="rgb_array")
    try:
        expert = fts_gym.make_expert(env)
        obs, info = env.reset(seed=seed)
        frames = [env.render()]
        samples = {"t": [float(info["t"])], "error": [float(info["error_norm"])]}
        step = 0
        done = False
        while not done:
            action, _ = expert.predict(obs, deterministic=True)
            obs, _, terminated, truncated, info = env.step(action)
            samples["t"].append(float(info["t"]))
            samples["error"].append(float(info["error_norm"]))
            done = terminated or truncated
            step += 1
            if step % stride == 0 or done:
                frames.append(env.render())
        base: Any = env.unwrapped
        samples["dt"] = [float(base.dt)]
        samples["tolerance"] = [float(base.goal_tolerance)]
        return [np.asarray(f) for f in frames if f is not None], samples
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


def write_figure(
    record: TaskRecord, frames: Sequence[np.ndarray], samples: dict[str, list[float]], path: Path
) -> Path:
    """The episode's first and last frames and its error norm (log scale) with the tolerance and the time to goal."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, error, tolerance = samples["t"], samples["error"], samples["tolerance"][0]
    settled = time_to_goal(t, error, tolerance)
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.4), gridspec_kw={"width_ratios": [1, 1, 1.6]})
    for ax, frame, title in zip(axes[:2], (frames[0], frames[-1]), (f"t = {t[0]:g} s", f"t = {t[-1]:g} s")):
        ax.imshow(frame)
        ax.set_title(title, fontsize=10)
        ax.axis("off")
    ax = axes[2]
    ax.semilogy(t, np.maximum(error, 1e-12), color=record.color, label="error norm")
    ax.axhline(tolerance, color="k", linestyle="--", linewidth=1, label=f"goal tolerance {tolerance:g}")
    if math.isfinite(settled):
        ax.axvline(settled, color="tab:green", linestyle=":", label=f"time to goal {settled:.3g} s")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("error norm")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, which="both", alpha=0.3)
    fig.suptitle(f"{record.short_name}: the paper's expert, one episode", fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--env", nargs="*", default=None, help="task ids or short names (default: every task)"
    )
    parser.add_argument("--missing", action="store_true", help="only the tasks without a GIF or a figure")
    parser.add_argument("--seed", type=int, default=0, help="reset seed of the episode (default 0)")
    parser.add_argument("--stride", type=int, default=2, help="keep every N-th frame (default 2)")
    parser.add_argument("--size", type=int, default=320, help="GIF side in pixels (default 320)")
    parser.add_argument("--out", type=Path, default=STATIC, help=f"output folder (default {STATIC.name})")
    args = parser.parse_args(argv)
    records = [get_task(e) for e in args.env] if args.env else list(tasks())
    for record in records:
        gif = args.out / OUT.name / f"{record.short_name}.gif"
        png = args.out / FIGURES.name / f"{record.short_name}-expert.png"
        if args.missing and gif.is_file() and png.is_file():
            continue
        frames, samples = expert_episode(record, args.seed, args.stride)
        write_gif(frames, gif, samples["dt"][0] * args.stride, args.size)
        write_figure(record, frames, samples, png)
        print(f"{record.id}: {len(frames)} frames -> {gif} ({gif.stat().st_size / 1024:.0f} KiB), {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
