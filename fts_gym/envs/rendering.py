"""Top-down pygame rendering of the fts_gym scenes (``render_mode="rgb_array"`` or ``"human"``).

:meth:`fts_gym.envs.base.FiniteTimeEnv.render` builds a scene dict and calls
:meth:`Renderer.draw`. pygame (the ``pygame-ce`` distribution, extra ``render``)
is imported only when the first renderer is made.

Scene keys
----------
``vehicle``   (2,) world position of the vehicle (1-D states are drawn at y = 0).
``heading``   angle in radians for an arrow, or None.
``goal``      (2,) goal or current reference point.
``path``      (N, 2) reference path to draw, or None.
``trail``     (M, 2) past vehicle positions.
``obstacles`` a sequence of ``(center (2,), radius, safe_distance)``, one per obstacle (may be empty).
``text``      one status line.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
from gymnasium.error import DependencyNotInstalled

#: Colors (RGB).
BACKGROUND = (255, 255, 255)
GRID = (228, 228, 228)
AXIS = (190, 190, 190)
OBSTACLE = (200, 40, 40)
SAFE_RING = (240, 140, 0)
GOAL = (20, 150, 60)
PATH = (60, 110, 230)
TRAIL = (130, 130, 130)
VEHICLE = (25, 25, 110)
HEADING = (250, 200, 0)
TEXT = (20, 20, 20)


def _import_pygame() -> Any:
    os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
    try:
        import pygame
    except ImportError as exc:
        raise DependencyNotInstalled('pygame is not installed, run `pip install "fts_gym[render]"`') from exc
    return pygame


def _points(value: Any) -> np.ndarray:
    """``value`` as an ``(N, 2)`` float array (1-D points padded with y = 0; empty -> (0, 2))."""
    if value is None:
        return np.zeros((0, 2))
    arr = np.asarray(value, dtype=np.float64)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.shape[1] == 1:
        arr = np.hstack([arr, np.zeros((len(arr), 1))])
    return arr[:, :2]


class Renderer:
    """Draw scene dicts on a square canvas that fits the world automatically.

    Parameters
    ----------
    render_mode : {"rgb_array", "human"}
        ``"rgb_array"``: :meth:`draw` returns a ``(size, size, 3)`` uint8 frame.
        ``"human"``: :meth:`draw` shows the frame in a window at ``fps`` and returns None.
    fps : int
        Frame rate of the human window.
    size : int
        Canvas side in pixels.

    Notes
    -----
    The view is the bounding box of everything in the scene plus a margin, with
    equal scales on both axes. It only grows during an episode (a new episode,
    recognized by a trail of at most one point, starts a fresh view), so a
    recorded video does not jitter.
    """

    def __init__(self, render_mode: str, fps: int = 20, size: int = 600) -> None:
        if render_mode not in ("rgb_array", "human"):
            raise ValueError(f"Renderer: render_mode must be 'rgb_array' or 'human', got {render_mode!r}")
        self.pygame = _import_pygame()
        self.render_mode = render_mode
        self.fps = int(fps)
        self.size = int(size)
        self._bounds: np.ndarray | None = None
        self._window: Any = None
        self._clock: Any = None
        self._font: Any = None
        self.pygame.font.init()
        self._font = self.pygame.font.Font(None, 22)
        self._surface = self.pygame.Surface((self.size, self.size))

    # ------------------------------------------------------------------ geometry
    def _fit(self, scene: dict[str, Any]) -> None:
        pts = [
            _points(scene.get("vehicle")),
            _points(scene.get("goal")),
            _points(scene.get("path")),
            _points(scene.get("trail")),
        ]
        for center, _, safe in scene.get("obstacles") or ():
            c = _points(center)[0]
            pts.append(np.array([c - safe, c + safe]))
        allp = np.vstack(pts)
        allp = allp[np.all(np.isfinite(allp), axis=1)]
        if allp.size == 0:
            allp = np.zeros((1, 2))
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        trail = scene.get("trail")
        if self._bounds is None or trail is None or len(trail) <= 1:
            self._bounds = np.array([lo, hi])
        else:
            self._bounds = np.array([np.minimum(self._bounds[0], lo), np.maximum(self._bounds[1], hi)])
        lo, hi = self._bounds
        span = max(float(np.max(hi - lo)), 1.0)
        center = (lo + hi) / 2.0
        half = 0.5 * span * 1.15 + 0.5
        self._origin = center - half
        self._scale = self.size / (2.0 * half)

    def to_screen(self, p: Any) -> tuple[int, int]:
        """World point -> pixel (y up)."""
        x, y = _points(p)[0]
        return int(round((x - self._origin[0]) * self._scale)), int(
            round(self.size - (y - self._origin[1]) * self._scale)
        )

    # ------------------------------------------------------------------ drawing
    def _grid(self) -> None:
        pg = self.pygame
        world = self.size / self._scale
        step = 10.0 ** np.floor(np.log10(world / 2.0))
        if world / step > 12:
            step *= 2
        start = np.floor(self._origin / step) * step
        for i in range(40):
            x = start[0] + i * step
            y = start[1] + i * step
            px = self.to_screen([x, self._origin[1]])[0]
            py = self.to_screen([self._origin[0], y])[1]
            color_x = AXIS if abs(x) < 1e-9 else GRID
            color_y = AXIS if abs(y) < 1e-9 else GRID
            if 0 <= px < self.size:
                pg.draw.line(self._surface, color_x, (px, 0), (px, self.size), 1)
            if 0 <= py < self.size:
                pg.draw.line(self._surface, color_y, (0, py), (self.size, py), 1)

    def draw(self, scene: dict[str, Any]) -> np.ndarray | None:
        """Draw ``scene``; return the frame (``rgb_array``) or show it (``human``)."""
        pg = self.pygame
        self._fit(scene)
        surf = self._surface
        surf.fill(BACKGROUND)
        self._grid()
        px = self._scale
        for center, radius, safe in scene.get("obstacles") or ():
            c = self.to_screen(center)
            pg.draw.circle(surf, OBSTACLE, c, max(1, int(round(radius * px))))
            pg.draw.circle(surf, SAFE_RING, c, max(2, int(round(safe * px))), 3)
        path = _points(scene.get("path"))
        if len(path) >= 2:
            pg.draw.lines(surf, PATH, False, [self.to_screen(p) for p in path], 2)
        trail = _points(scene.get("trail"))
        if len(trail) >= 2:
            pg.draw.lines(surf, TRAIL, False, [self.to_screen(p) for p in trail], 2)
        goal = scene.get("goal")
        g = None
        if goal is not None:  # the cross under the vehicle, the ring over it (visible while tracking)
            g = self.to_screen(goal)
            pg.draw.line(surf, GOAL, (g[0] - 18, g[1]), (g[0] + 18, g[1]), 2)
            pg.draw.line(surf, GOAL, (g[0], g[1] - 18), (g[0], g[1] + 18), 2)
        vehicle = scene.get("vehicle")
        if vehicle is not None:
            v = self.to_screen(vehicle)
            pg.draw.circle(surf, VEHICLE, v, 10)
            heading = scene.get("heading")
            if heading is not None and np.isfinite(heading):
                d = np.array([np.cos(heading), -np.sin(heading)])
                tip = (v[0] + d[0] * 32, v[1] + d[1] * 32)
                n = np.array([-d[1], d[0]])
                base = (v[0] + d[0] * 20, v[1] + d[1] * 20)
                pg.draw.line(surf, HEADING, v, tip, 4)
                pg.draw.polygon(
                    surf,
                    HEADING,
                    [tip, (base[0] + n[0] * 7, base[1] + n[1] * 7), (base[0] - n[0] * 7, base[1] - n[1] * 7)],
                )
        if g is not None:
            pg.draw.circle(surf, GOAL, g, 14, 3)
        text = scene.get("text")
        if text:
            surf.blit(self._font.render(str(text), True, TEXT), (8, 8))
        if self.render_mode == "human":
            if self._window is None:
                pg.display.init()
                pg.display.set_caption("fts_gym")
                self._window = pg.display.set_mode((self.size, self.size))
                self._clock = pg.time.Clock()
            self._window.blit(surf, (0, 0))
            pg.event.pump()
            pg.display.flip()
            self._clock.tick(self.fps)
            return None
        return np.ascontiguousarray(np.transpose(pg.surfarray.array3d(surf), (1, 0, 2)), dtype=np.uint8)

    def close(self) -> None:
        """Close the window (human mode)."""
        if self._window is not None:
            self.pygame.display.quit()
            self._window = None


__all__ = ["Renderer"]
