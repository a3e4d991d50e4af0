"""The fig:BF Scene figure (fts_gym.benchmark.figures_scene): the working domain of Theorem BF FTS and the excluded ray."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from matplotlib.path import Path as MplPath

import fts_gym
from fts_gym.benchmark.figures_scene import SCENE_FIGURE, _flow_path, _tube, scene_figure
from fts_gym.controllers import barrier_gradient, saddle_point


@pytest.fixture(scope="module")
def layout():
    env = gym.make("fts_gym/ObstacleReaching-v0").unwrapped
    expert = fts_gym.make_expert(env)
    goal, obstacle = np.asarray(env.goal), np.asarray(env.obstacle)
    saddle = saddle_point(goal, obstacle, env.safe_distance, expert.epsilon)
    direction = (obstacle - goal) / np.linalg.norm(obstacle - goal)
    return env, expert, goal, obstacle, saddle, direction


def test_tube_outline_is_the_set_within_r_of_the_ray(layout) -> None:
    _, _, _, obstacle, _, direction = layout
    outline = MplPath(_tube(obstacle, direction, 0.5, 40.0))
    rng = np.random.default_rng(0)
    points = obstacle + rng.uniform(-6.0, 6.0, size=(4000, 2))
    s = (points - obstacle) @ direction
    foot = obstacle + np.maximum(s, 0.0)[:, None] * direction
    distance = np.linalg.norm(points - foot, axis=1)
    inside = outline.contains_points(points)
    clear = np.abs(distance - 0.5) > 0.02  # away from the polygonized boundary
    assert np.array_equal(inside[clear], distance[clear] < 0.5)


def test_saddle_lies_on_the_ray_and_a_start_on_the_ray_flows_to_it(layout) -> None:
    env, expert, goal, obstacle, saddle, direction = layout
    theta = (saddle - goal) @ (obstacle - goal) / np.dot(obstacle - goal, obstacle - goal)
    assert theta > 1.0
    assert np.linalg.norm(goal + theta * (obstacle - goal) - saddle) < 1e-12
    grad = barrier_gradient(
        (saddle - goal)[None], (saddle - obstacle)[None], env.safe_distance, expert.epsilon
    )
    assert np.linalg.norm(grad) < 1e-12
    path = _flow_path(expert, goal, obstacle, saddle + 3.0 * direction, saddle, 60.0)
    normal = np.array([-direction[1], direction[0]])
    assert np.abs((path - saddle) @ normal).max() < 1e-9  # stays on the ray
    assert np.linalg.norm(path[-1] - saddle) < 1.1e-3  # and ends at the saddle, not the goal


def test_scene_figure_writes_a_png(tmp_path, layout) -> None:
    env, expert, goal, obstacle, *_ = layout
    path = scene_figure(tmp_path, "fts_gym/ObstacleReaching-v0")
    assert path.name == SCENE_FIGURE
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 50_000
    from_origin = _flow_path(expert, goal, obstacle, np.zeros(2), goal, 60.0)
    assert np.linalg.norm(from_origin[-1] - goal) < 1.1e-3
    assert np.linalg.norm(from_origin - obstacle, axis=1).min() > env.safe_distance  # stays in D_o
    with pytest.raises(ValueError, match="ray_radius must be > 0"):
        scene_figure(tmp_path, "fts_gym/ObstacleReaching-v0", ray_radius=0.0)
    with pytest.raises(ValueError, match="planar"):
        scene_figure(tmp_path, "fts_gym/ObstacleReaching-v0", env_kwargs={"n": 3})
