"""Tests of fts_gym.envs.rendering through the envs' render()."""

from __future__ import annotations

import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled

from fts_gym.envs import rendering
from fts_gym.envs.rendering import GOAL, OBSTACLE, PATH, SAFE_RING, TRAIL, VEHICLE, Renderer


def _has_color(frame: np.ndarray, color: tuple[int, int, int], min_pixels: int = 20) -> bool:
    return int(np.all(frame == np.array(color, dtype=np.uint8), axis=-1).sum()) >= min_pixels


def test_rgb_array_frames_are_uint8_hxwx3_and_change(env_id: str, make_env) -> None:
    env = make_env(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    assert isinstance(first, np.ndarray) and first.dtype == np.uint8
    assert first.ndim == 3 and first.shape[2] == 3 and first.shape[0] > 100 and first.shape[1] > 100
    for _ in range(10):
        env.step(np.full(env.action_space.shape, 0.8, dtype=np.float32))
        frame = env.render()
    assert frame.shape == first.shape
    assert not np.array_equal(frame, first)  # the vehicle moved
    assert _has_color(frame, VEHICLE) and _has_color(frame, GOAL) and _has_color(frame, TRAIL)


def test_obstacle_scene_shows_obstacle_ring_and_goal_where_they_are(make_env) -> None:
    env = make_env("fts_gym/ObstacleReaching-v0", render_mode="rgb_array")
    env.reset(seed=0, options={"initial_state": [0.0, 0.0]})
    frame = env.render()
    renderer = env.unwrapped._renderer
    assert _has_color(frame, OBSTACLE, 200) and _has_color(frame, SAFE_RING, 50)
    cx, cy = renderer.to_screen(env.unwrapped.obstacle)
    assert tuple(frame[cy, cx]) == OBSTACLE  # the obstacle disc is drawn at the obstacle's pixel
    gx, gy = renderer.to_screen(env.unwrapped.goal)
    assert tuple(frame[gy, gx + 11]) == GOAL  # the goal cross arm
    h, w, _ = frame.shape
    for p in (env.unwrapped.goal, env.unwrapped.obstacle, [0.0, 0.0]):  # auto-fit: everything on screen
        x, y = renderer.to_screen(p)
        assert 0 <= x < w and 0 <= y < h


def test_tracking_scene_draws_the_reference_path_and_heading(make_env) -> None:
    env = make_env("fts_gym/UnicycleTracking-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert _has_color(frame, PATH, 50)
    assert _has_color(frame, rendering.HEADING, 20)


def test_renderer_draws_one_dimensional_points_and_no_obstacle() -> None:
    renderer = Renderer("rgb_array", fps=10, size=200)
    scene = {
        "vehicle": np.array([1.0]),
        "heading": None,
        "goal": np.array([0.0]),
        "path": None,
        "trail": np.zeros((0, 1)),
        "obstacle": None,
        "text": "1-D",
    }
    frame = renderer.draw(scene)
    assert frame.shape == (200, 200, 3)
    assert not _has_color(frame, OBSTACLE, 1)
    assert _has_color(frame, VEHICLE)


def test_human_mode_opens_a_window_and_returns_none(make_env) -> None:
    env = make_env("fts_gym/LinearSystem-v0", render_mode="human")
    env.reset(seed=0)  # human mode renders on reset and step
    env.step(np.zeros(2, dtype=np.float32))
    assert env.render() is None
    assert env.unwrapped._renderer._window is not None
    env.close()
    assert env.unwrapped._renderer is None


def test_bad_render_mode_is_rejected() -> None:
    with pytest.raises(ValueError, match="render_mode must be"):
        Renderer("ascii", 10)


def test_missing_pygame_names_the_render_extra(monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` raise ImportError
    with pytest.raises(DependencyNotInstalled, match=r'pip install "fts_gym\[render\]"'):
        Renderer("rgb_array", 10)


def test_record_video_writes_an_mp4(tmp_path) -> None:
    from gymnasium.wrappers import RecordVideo

    env = RecordVideo(
        gym.make("fts_gym/ObstacleReaching-v0", render_mode="rgb_array", max_episode_steps=15),
        str(tmp_path / "videos"),
        episode_trigger=lambda i: True,
        disable_logger=True,
    )
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(np.array([0.5, 0.5], dtype=np.float32))
        done = terminated or truncated
    env.close()
    videos = list((tmp_path / "videos").glob("*.mp4"))
    assert len(videos) == 1 and videos[0].stat().st_size > 1000
