"""The envs' side of a :class:`~fts_gym.systems.perturbations.Perturbation`: draws, hooks and infos.

:func:`install` gives an env (single, or each of the two models inside a
native vector env) a :class:`PerturbedEnv` runtime, or ``None`` when the
perturbation is absent or off, so a nominal env keeps its own code, bit for bit.
The runtime

* replaces the env's ``_advance`` (an instance attribute: the nominal class
  method is untouched) by the exact perturbed step of :mod:`fts_gym.systems.perturbations`
  when the physics changes (disturbance, mismatch, delay);
* carries the input delay's queue as extra hidden state components (zeros at
  every start, so a restart of a vector sub-env empties its queue too);
* draws, from the env's own generator (a vector sub-env's own stream), the
  per-episode parameter errors right after the episode's start, the random
  disturbance of every step, and the observation noise of every observation;
* adds ``info`` entries: ``disturbance`` (the held disturbance of the step),
  ``applied_input`` (the physical input that reached the plant, with a delay),
  ``observation_noise`` (the noise added to the observation) at every step, and
  ``mismatch`` (the episode's relative parameter errors) at reset.

A vector env draws exactly what a loop of single envs seeded alike draws, in
the same order per stream, and applies the same float64 operations elementwise,
so the two stay bitwise identical (tests/test_perturbations.py). Under a partial
``reset_mask`` the sub-envs that are not reset report their observation
re-measured without fresh noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from fts_gym.envs._streams import RandomBatch
from fts_gym.systems import ARRAY, SCALAR, canonical_form
from fts_gym.systems.perturbations import (
    Perturbation,
    dense_affine_step,
    disturbance_at,
    perturbed_linear_coefficients,
    perturbed_unicycle_step,
    relative_errors,
    scalar_coefficients,
)


class PerturbedPlant:
    """How one env's plant is perturbed: its parameters, the coefficients they give, its step, its sensors."""

    #: Parameters the mismatch scales (their count is the number of relative errors drawn).
    count: int
    #: Noise components (the measured quantities), and which observation component each observation reads.
    noise_dim: int

    def __init__(self, env: Any, unmatched: bool) -> None:
        self.env, self.unmatched = env, unmatched
        self.dt = env._dt

    def coefficients(self, deltas: Sequence[float]) -> list[float]:
        raise NotImplementedError

    def step(self, state: list[Any], u: list[Any], d: list[Any], c: list[Any], ops: Any) -> list[Any]:
        raise NotImplementedError

    def add_noise(self, obs: Any, noise: list[Any], ops: Any) -> None:
        """Add the noise components to the observation components ``obs`` (a list, or an array's columns)."""
        for j, i in enumerate(self.noise_of_obs):
            if i is not None:
                obs[j] = obs[j] + noise[i]

    noise_of_obs: tuple[int | None, ...] = ()


class LinearPlant(PerturbedPlant):
    """NIntegrator (``a`` and the input gain) and LinearSystem (``A`` and ``B``): ``x+ = Ad x + Bd u + Ed d``."""

    def __init__(self, env: Any, unmatched: bool) -> None:
        super().__init__(env, unmatched)
        self.n = env.state_dim
        self.canonical = hasattr(env, "a")
        self.count = self.n + 1 if self.canonical else self.n * self.n + self.n * env.action_dim
        self.noise_dim = self.n
        self.noise_of_obs = tuple(range(self.n))

    def coefficients(self, deltas: Sequence[float]) -> list[float]:
        env, n = self.env, self.n
        scale = np.array([1.0 + v for v in deltas])
        if self.canonical:
            A, B = canonical_form(np.asarray(env.a) * scale[:n])
            B = B * scale[n]
        else:
            A = np.asarray(env.A) * scale[: n * n].reshape(n, n)
            B = np.asarray(env.B) * scale[n * n :].reshape(env.B.shape)
        return perturbed_linear_coefficients(A, B, self.dt, self.unmatched, type(env).__name__)

    def step(self, state: list[Any], u: list[Any], d: list[Any], c: list[Any], ops: Any) -> list[Any]:
        return dense_affine_step(c, [*state, *u, *d], self.n)


class ScalarPlant(PerturbedPlant):
    """ScalarTracking: ``a`` and ``b`` (Lemma Sclr FT's plant); the sensor measures ``x``."""

    count = 2
    noise_dim = 1
    noise_of_obs = (0, None, None)

    def coefficients(self, deltas: Sequence[float]) -> list[float]:
        env = self.env
        ad, bd, integral = scalar_coefficients(
            env.a * (1.0 + deltas[0]), env.b * (1.0 + deltas[1]), self.dt, type(env).__name__
        )
        return [ad, bd, integral if self.unmatched else bd]

    def step(self, state: list[Any], u: list[Any], d: list[Any], c: list[Any], ops: Any) -> list[Any]:
        return [c[0] * state[0] + c[1] * u[0] + c[2] * d[0]]


class IntegratorPlant(PerturbedPlant):
    """ObstacleReaching: ``x' = G (u + d)`` (matched) or ``G u + d``, ``G`` the per-component input gains."""

    def __init__(self, env: Any, unmatched: bool) -> None:
        super().__init__(env, unmatched)
        n = self.count = self.noise_dim = env.state_dim
        self.noise_of_obs = tuple(list(range(n)) * 2)  # the position's noise shows in both offsets

    def coefficients(self, deltas: Sequence[float]) -> list[float]:
        return [1.0 + v for v in deltas]

    def step(self, state: list[Any], u: list[Any], d: list[Any], c: list[Any], ops: Any) -> list[Any]:
        dt = self.dt
        if self.unmatched:
            return [x + dt * (g * ui + di) for x, g, ui, di in zip(state, c, u, d)]
        return [x + dt * (g * (ui + di)) for x, g, ui, di in zip(state, c, u, d)]


class DiscFieldPlant(IntegratorPlant):
    """MultiObstacleReaching: :class:`IntegratorPlant`'s plant; the position's noise shows in the goal offset and every obstacle offset."""

    def __init__(self, env: Any, unmatched: bool) -> None:
        super().__init__(env, unmatched)
        self.noise_of_obs = (0, 1) + (0, 1, None) * env.num_obstacles


class UnicyclePlant(PerturbedPlant):
    """UnicycleTracking: speed and turn-rate gains; sensors measure ``x, y`` and the heading."""

    count = 2
    noise_dim = 3

    def coefficients(self, deltas: Sequence[float]) -> list[float]:
        return [1.0 + v for v in deltas]

    def step(self, state: list[Any], u: list[Any], d: list[Any], c: list[Any], ops: Any) -> list[Any]:
        if self.unmatched:
            return perturbed_unicycle_step(state, c[0] * u[0], c[1] * u[1], d, self.dt, ops)
        return perturbed_unicycle_step(state, c[0] * (u[0] + d[0]), c[1] * (u[1] + d[1]), None, self.dt, ops)

    def add_noise(self, obs: Any, noise: list[Any], ops: Any) -> None:
        # Position noise on the error, heading noise rotates (cos theta, sin theta).
        obs[0] = obs[0] + noise[0]
        obs[1] = obs[1] + noise[1]
        cn, sn = ops.cos(noise[2]), ops.sin(noise[2])
        c, s = obs[2], obs[3]
        obs[2] = c * cn - s * sn
        obs[3] = s * cn + c * sn


def install(env: Any, perturbation: Any, plant: type[PerturbedPlant]) -> None:
    """Parse ``perturbation`` (see :meth:`Perturbation.parse`) and set ``env._perturbed`` (``None`` if off).

    ``plant`` is the env's :class:`PerturbedPlant`: how its parameters, step and sensors are perturbed.
    """
    owner = type(env).__name__
    parsed = Perturbation.parse(owner, perturbation)
    env.perturbation = parsed
    env._perturbed = None if parsed is None or parsed.is_off else PerturbedEnv(env, parsed, plant)


class PerturbedEnv:
    """The perturbation runtime of one env instance (see the module docstring)."""

    def __init__(self, env: Any, perturbation: Perturbation, plant: type[PerturbedPlant]) -> None:
        self.env, self.p = env, perturbation
        owner = type(env).__name__
        unmatched = perturbation.channel == "unmatched"
        self.plant = plant(env, unmatched)
        self.physical = env.state_dim
        self.width = env.state_dim + env.hidden_dim  # the nominal internal state (physical + carried)
        self.m = env.action_dim
        self.disturbance_dim = self.physical if unmatched else self.m
        self.magnitudes = perturbation.magnitudes(self.disturbance_dim, owner)
        self.delay = perturbation.delay
        self.venv: Any = None
        self.last_d: list[Any] | None = None
        self.last_applied: list[Any] | None = None
        self.last_noise: list[Any] | None = None
        nominal = [0.0] * self.plant.count
        env._perturbed_c = self.plant.coefficients(relative_errors(perturbation, self.plant.count, nominal))
        env._mismatch_c = relative_errors(perturbation, self.plant.count, [0.5] * self.plant.count)
        if perturbation.has_mismatch and perturbation.randomize_mismatch:
            # The extreme draws (every error +mismatch, every error -mismatch) are the plants that grow
            # fastest: refuse now, not at a later reset, a range whose steps leave float64.
            for corner in (1.0, 0.0):
                self.plant.coefficients(
                    relative_errors(perturbation, self.plant.count, [corner] * self.plant.count)
                )
        if perturbation.changes_physics:
            env._advance = self.advance
            if self.delay:
                env.hidden_dim = env.hidden_dim + self.delay * self.m
                nominal_augment = env._augment
                env._augment = lambda starts: np.hstack(
                    [nominal_augment(starts), np.zeros((len(starts), self.delay * self.m))]
                )
                nominal_measure, width = env._measure, self.width
                env._measure = lambda state, k, ops: nominal_measure(state[:width], k, ops)

    def bind(self, venv: Any) -> None:
        """Draw per-step randomness from a native vector env's streams (this runtime is its batch model's)."""
        self.venv = venv

    # ------------------------------------------------------------------ random draws
    def _stepping(self) -> np.ndarray | None:
        """The vector sub-envs that step now (not restarting), or ``None`` for a single env."""
        venv = self.venv
        if venv is None:
            return None
        if venv._any_done and venv.autoreset_mode is AutoresetMode.NEXT_STEP:
            return np.flatnonzero(~venv._done)
        return np.arange(venv.num_envs)

    def _uniform(self, indices: np.ndarray | None, count: int) -> list[Any]:
        """``count`` components of ``U(0, 1)`` draws: floats (single env) or arrays over ``indices``."""
        if indices is None:
            return self.env.np_random.random(count).tolist()
        draws = self.venv._streams.uniform(indices, count)
        return list(draws.T)

    def _normal(self, indices: np.ndarray | None, count: int) -> list[Any]:
        if indices is None:
            return self.env.np_random.standard_normal(count).tolist()
        generators = self.venv._streams.generators(indices)
        draws = np.array([g.standard_normal(count) for g in generators]).reshape(len(indices), count)
        return list(draws.T)

    def draw_episodes(self, streams: RandomBatch, params: list[dict[str, list[float]]], k: int) -> list[Any]:
        """Per-episode parameter errors of ``k`` starting episodes (after their starts, from their streams)."""
        if not params:
            params = [{} for _ in range(k)]
        if not (self.p.has_mismatch and self.p.randomize_mismatch):
            return params
        draws = streams.uniform(self.plant.count)
        for row, episode in zip(draws, params):
            deltas = relative_errors(self.p, self.plant.count, row.tolist())
            coefficients = self.plant.coefficients(deltas)
            episode["_perturbed_c"], episode["_mismatch_c"] = coefficients, deltas
            self.env._perturbed_c, self.env._mismatch_c = coefficients, deltas
        return params

    # ------------------------------------------------------------------ physics
    def _disturbance(self, k: Any, ops: Any) -> list[Any]:
        p, size = self.p, self.disturbance_dim
        if not p.has_disturbance:
            return [0.0] * size
        if p.disturbance != "random":
            return disturbance_at(p, k, self.env._dt, self.magnitudes, ops)
        stepping = self._stepping()
        draws = self._uniform(stepping, size)
        if stepping is None:
            return [m * (2.0 * v - 1.0) for m, v in zip(self.magnitudes, draws)]
        out = []
        for m, v in zip(self.magnitudes, draws):
            full = np.zeros(self.venv.num_envs)
            full[stepping] = m * (2.0 * v - 1.0)
            out.append(full)
        return out

    def advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        """The perturbed exact step (replaces the env's ``_advance``): delay, disturbance, mismatch."""
        width, m = self.width, self.m
        if self.delay:
            applied, queue = list(state[width : width + m]), list(state[width + m :]) + list(u)
        else:
            applied, queue = u, []
        d = self._disturbance(k, ops)
        self.last_d, self.last_applied = d, applied
        return self.plant.step(state[:width], applied, d, self.env._perturbed_c, ops) + queue

    # ------------------------------------------------------------------ observations and infos
    def _noisy(self, obs: Any, indices: np.ndarray | None, ops: Any) -> None:
        count, scale = self.plant.noise_dim, self.p.noise_scale
        if self.p.noise == "gaussian":
            noise = [scale * z for z in self._normal(indices, count)]
        else:
            noise = [scale * (2.0 * v - 1.0) for v in self._uniform(indices, count)]
        self.last_noise = noise
        self.plant.add_noise(obs, noise, ops)

    def _extra(self, rows: int | None, at_reset: bool) -> dict[str, Any]:
        """The info entries of an observation (``rows``: a vector env's sub-env count, else ``None``)."""

        def block(components: list[Any] | None, size: int) -> np.ndarray:
            if rows is None:
                return np.zeros(size) if components is None else np.array(components, dtype=np.float64)
            out = np.zeros((rows, size))
            for j, c in enumerate(components or ()):
                out[:, j] = c
            return out

        p = self.p
        info: dict[str, Any] = {}
        if p.has_noise:
            info["observation_noise"] = block(self.last_noise, self.plant.noise_dim)
        if p.has_mismatch:
            info["mismatch"] = None  # the episode's values, filled by the caller
        if p.has_disturbance:
            info["disturbance"] = block(None if at_reset else self.last_d, self.disturbance_dim)
        if self.delay:
            info["applied_input"] = block(None if at_reset else self.last_applied, self.m)
        return info

    def on_single_reset(self, obs: list[float], info: dict[str, Any]) -> None:
        """A single env's reset: noise on ``obs`` (in place) and the info entries."""
        if self.p.has_noise:
            self._noisy(obs, None, SCALAR)
        extra = self._extra(None, True)
        if "mismatch" in extra:
            extra["mismatch"] = np.array(self.env._mismatch_c, dtype=np.float64)
        info.update(extra)

    def on_single_step(self, obs: list[float], info: dict[str, Any]) -> None:
        """A single env's step: noise on ``obs`` (in place) and the info entries."""
        if self.p.has_noise:
            self._noisy(obs, None, SCALAR)
        extra = self._extra(None, False)
        if "mismatch" in extra:
            extra["mismatch"] = np.array(self.env._mismatch_c, dtype=np.float64)
        info.update(extra)

    def on_vector_rows(
        self, venv: Any, obs: np.ndarray, infos: dict[str, Any], indices: np.ndarray | None
    ) -> None:
        """A native vector env's observation rows ``obs`` and info rows: of the sub-envs ``indices``
        being reset, or (``indices=None``) of a step of every sub-env (before ``venv``'s done
        flags move on: the restarting sub-envs of a ``NEXT_STEP`` autoreset are still marked).

        Binds this runtime (the vector env's batch model's) to ``venv``'s streams on first use.
        """

        self.venv = venv
        at_reset = indices is not None
        rows = venv.num_envs if indices is None else len(indices)
        indices = np.arange(rows) if indices is None else indices
        if self.p.has_noise:
            columns = [obs[:, j] for j in range(obs.shape[1])]
            self._noisy(columns, indices, ARRAY)
            for j, column in enumerate(columns):
                obs[:, j] = column
        extra = self._extra(rows, at_reset)
        if "mismatch" in extra:
            values = self.env._mismatch_c
            extra["mismatch"] = np.array(
                [np.broadcast_to(np.asarray(v)[indices] if np.ndim(v) else v, (rows,)) for v in values]
            ).T.copy()
        if not at_reset:
            stepping = self._stepping()
            if stepping is not None and len(stepping) < rows:  # restarts applied no input, no disturbance
                restarted = np.setdiff1d(indices, stepping)
                for key in ("disturbance", "applied_input"):
                    if key in extra:
                        extra[key][restarted] = 0.0
        for key, value in extra.items():
            infos[key] = value
            if not at_reset:
                infos["_" + key] = np.ones(rows, dtype=bool)
