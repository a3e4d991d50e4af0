"""NIntegrator and LinearSystem: linear plants stepped by the exact matrix exponential (paper section "finite time stability of LTI systems")."""

from __future__ import annotations

from collections.abc import Sequence
from operator import sub
from typing import Any

import numpy as np

from fts_gym.core.validation import (
    MAX_STATE_DIM,
    bounded_array,
    bounded_positive,
    dimension,
    finite_array,
    optional_integer,
)
from fts_gym.envs._perturbed import LinearPlant
from fts_gym.envs._perturbed import install as install_perturbation
from fts_gym.envs._streams import RandomBatch
from fts_gym.envs.base import FiniteTimeEnv, TaskParameter
from fts_gym.envs.vector import FiniteTimeVectorEnv
from fts_gym.systems import SCALAR, LinearZOH, canonical_form, squared_norm

DEFAULT_A = np.array([[0.0, 1.0], [2.0, -1.0]])
DEFAULT_B = np.array([[1.0, 0.0], [0.5, 1.0]])


class _LinearPlantEnv(FiniteTimeEnv):
    """Shared physics of the two linear envs: ``x' = A x + B u`` toward a constant ``target``."""

    state_doc = "the state x"
    start_spread = TaskParameter()

    def _build(self, A: np.ndarray, B: np.ndarray, target: np.ndarray, dt: float) -> None:
        self.state_dim, self.action_dim = B.shape
        self.obs_dim = self.state_dim
        name = type(self).__name__
        self._zoh = LinearZOH(A, B, bounded_positive(name, "dt", dt), owner=name)
        self._target_c = [float(v) for v in target]

    def _advance(self, state: list[Any], k: Any, u: list[Any], ops: Any) -> list[Any]:
        return self._zoh.step(state, u)

    def _measure(self, state: list[Any], k: Any, ops: Any) -> tuple[list[Any], Any, Any, Any]:
        error = list(map(sub, state, self._target_c))  # x - r per component (map: the cheapest loop)
        return error, ops.sqrt_owned(squared_norm(error)), None, None  # the norm; no safety constraint

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        # U(-s, s) as s (2 U(0, 1) - 1): Generator.random is the draw a vector env batches.
        unit = streams.uniform(self.state_dim)
        return self.start_spread * (2.0 * unit - 1.0)

    def _scene(self) -> dict[str, Any]:
        target = np.array(self._target_c)
        return {
            "vehicle": np.array(self._state[:2]),
            "heading": None,
            "goal": target[:2],
            "path": None,
            "trail": np.array(self._trail),
            "obstacles": (),
            "text": f"t={self.t:5.2f}s  |x-x_d|={self._error_norm(self._state, self._step_index, SCALAR):.3f}",
        }


class NIntegratorEnv(_LinearPlantEnv):
    r"""Steer a controllable canonical-form system to ``x_d = [5, 0, ..., 0]``.

    ## Description
    Paper eq. ``lin-sys`` / ``n-int``: :math:`\dot x_i = x_{i+1}` for ``i < n`` and
    :math:`\dot x_n = \sum_i a_i x_i + u`, with scalar input ``u``. The default
    ``a = 0`` is a chain of ``n = 4`` integrators; the target is the paper's
    :math:`x^d = [5, 0, 0, 0]`. The state is advanced by the exact
    zero-order-hold solution, from the matrix exponential of the augmented
    system computed once at construction.

    ## Action Space
    ``Box(-1, 1, (1,), float32)``; ``u = clip(a, -1, 1) * action_scale`` (default 20).

    ## Observation Space
    ``Box(-inf, inf, (n,), float64)``: the error ``x - x_d`` (state units).

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = ||x - x_d||`` and
    ``error_scale = 5``; no safety constraint.

    ## Starting State
    ``U([-start_spread, start_spread]^n)`` with ``start_spread = 1``; or
    ``reset(options={"initial_state": x})``.

    ## Episode End
    Never terminates; truncated after ``max_episode_steps`` (300 steps = 15 s).

    ## Arguments
    ``gym.make("fts_gym/NIntegrator-v0", n=4, a=None, target=None, dt=0.05,
    action_scale=20.0, goal_tolerance=0.05, start_spread=1.0, render_mode=None, perturbation=None)``;
    ``a`` has ``n`` entries, ``target`` is ``x_d`` (any vector; the paper's
    controller needs ``x_d = [x_1^d, 0, ..., 0]`` when ``a != 0``).

    ## Perturbations
    ``perturbation`` (a :class:`~fts_gym.systems.perturbations.Perturbation`, a dict of its
    fields or a JSON string; off by default): matched ``x' = A x + B (u + d)`` or unmatched
    ``x' = A x + B u + d`` with ``d`` held over the period, stepped exactly by the
    exponential of the matrix augmented with the inputs ``[u, d]``; the mismatch scales
    ``a`` and the input gain (``B = (1 + delta) e_n``); sensor noise on every observed component; input delay of whole periods. Infos:
    ``disturbance``, ``observation_noise``, ``mismatch``, ``applied_input``.

    ## Version History
    * v0: initial version (perturbations added as an option, off by default: the
      nominal task is bit for bit unchanged, so no version bump).
    """

    a = TaskParameter()
    target = TaskParameter()
    error_scale = 5.0

    def __init__(
        self,
        n: int = 4,
        a: Sequence[float] | None = None,
        target: Sequence[float] | None = None,
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 20.0,
        goal_tolerance: float = 0.05,
        start_spread: float = 1.0,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        name = type(self).__name__
        n = dimension(name, "n", n, 1, MAX_STATE_DIM)
        self.a = bounded_array(name, "a", np.zeros(n) if a is None else a, (n,))
        default_target = np.zeros(n)
        default_target[0] = 5.0
        self.target = bounded_array(name, "target", default_target if target is None else target, (n,))
        self.start_spread = bounded_positive(name, "start_spread", start_spread)
        A, B = canonical_form(self.a)
        self._build(A, B, self.target, dt)
        super().__init__(dt, action_scale, goal_tolerance, render_mode)
        install_perturbation(self, perturbation, LinearPlant)


class LinearSystemEnv(_LinearPlantEnv):
    r"""Stabilize ``x' = A x + B u`` with square, full-rank ``B`` at the origin.

    ## Description
    The multi-input plant of Theorem ``FTS Lin Sys``. The default plant is the
    unstable saddle

    .. math:: A = \begin{bmatrix} 0 & 1 \\ 2 & -1 \end{bmatrix},\quad
              B = \begin{bmatrix} 1 & 0 \\ 0.5 & 1 \end{bmatrix}

    (eigenvalues of ``A``: 1 and -2). Any square ``A`` with a square, full-rank ``B``
    may be given; ``random_system_seed=s`` instead draws ``A`` with standard normal
    entries and ``B = Q diag(d)`` (``Q`` random orthogonal, ``d ~ U(0.5, 2)``,
    so full rank, hence controllable) of size ``n`` from ``numpy.random.default_rng(s)``.
    The exact zero-order-hold step is computed once, at construction.

    ## Action Space
    ``Box(-1, 1, (n,), float32)``; ``u = clip(a, -1, 1) * action_scale`` (default 10).

    ## Observation Space
    ``Box(-inf, inf, (n,), float64)``: the state ``x`` (the target is the origin).

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = ||x||``, ``error_scale = 1``.

    ## Starting State
    ``U([-start_spread, start_spread]^n)`` with ``start_spread = 2``; or
    ``reset(options={"initial_state": x})``.

    ## Episode End
    Never terminates; truncated after ``max_episode_steps`` (100 steps = 5 s).

    ## Arguments
    ``gym.make("fts_gym/LinearSystem-v0", A=None, B=None, random_system_seed=None, n=None,
    dt=0.05, action_scale=10.0, goal_tolerance=0.05, start_spread=2.0, render_mode=None, perturbation=None)``

    ## Perturbations
    ``perturbation`` (a :class:`~fts_gym.systems.perturbations.Perturbation`, a dict of its
    fields or a JSON string; off by default): matched ``x' = A x + B (u + d)`` or unmatched
    ``x' = A x + B u + d`` with ``d`` held over the period, stepped exactly by the
    exponential of the matrix augmented with the inputs ``[u, d]``; the mismatch scales
    every entry of ``A`` and ``B``; sensor noise on every observed component; input delay of whole periods. Infos:
    ``disturbance``, ``observation_noise``, ``mismatch``, ``applied_input``.

    ## Version History
    * v0: initial version (perturbations added as an option, off by default: the
      nominal task is bit for bit unchanged, so no version bump).
    """

    A = TaskParameter()
    B = TaskParameter()

    def __init__(
        self,
        A: Any = None,
        B: Any = None,
        random_system_seed: int | None = None,
        n: int | None = None,
        dt: float = 0.05,
        action_scale: float | Sequence[float] = 10.0,
        goal_tolerance: float = 0.05,
        start_spread: float = 2.0,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        name = type(self).__name__
        requested_n = optional_integer(name, "n", n, 1)
        n = 2 if requested_n is None else requested_n
        if requested_n is not None and requested_n > MAX_STATE_DIM:
            raise ValueError(
                f"{name}: n must be at most {MAX_STATE_DIM} (a documented limit), got {requested_n!r}"
            )
        if random_system_seed is not None:
            if A is not None or B is not None:
                raise ValueError(f"{name}: give either A and B or random_system_seed, not both")
            A, B = random_controllable_pair(n, dimension(name, "random_system_seed", random_system_seed, 0))
        A = finite_array(name, "A", DEFAULT_A if A is None else A)
        if A.ndim != 2 or A.shape[0] != A.shape[1]:
            raise ValueError(f"{name}: A must be a square matrix, got shape {A.shape}: {A.tolist()}")
        if A.shape[0] > MAX_STATE_DIM:
            raise ValueError(
                f"{name}: A is {A.shape[0]} x {A.shape[0]}; at most {MAX_STATE_DIM} states (a documented limit)"
            )
        if requested_n is not None and requested_n != A.shape[0]:
            raise ValueError(
                f"{name}: n={requested_n} does not match the plant ({A.shape[0]} states); n sets the size only "
                "with random_system_seed (A and B give their own size, the default plant has 2 states)"
            )
        if B is None and A.shape != DEFAULT_B.shape:
            raise ValueError(
                f"{name}: A has shape {A.shape}, so B (default {DEFAULT_B.shape}) must be given too, with shape {A.shape}"
            )
        B = finite_array(name, "B", DEFAULT_B if B is None else B)
        if B.shape != A.shape:
            raise ValueError(f"{name}: B must be square with the shape of A {A.shape}, got shape {B.shape}")
        if np.linalg.matrix_rank(B) < B.shape[0]:
            raise ValueError(
                f"{name}: B must be full rank (Theorem FTS Lin Sys needs B invertible), got singular B={B.tolist()}"
            )
        self.A, self.B = A, B
        self.start_spread = bounded_positive(name, "start_spread", start_spread)
        self._build(A, B, np.zeros(A.shape[0]), dt)
        super().__init__(dt, action_scale, goal_tolerance, render_mode)
        install_perturbation(self, perturbation, LinearPlant)


def random_controllable_pair(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Draw ``A`` (standard normal) and a well-conditioned, full-rank ``B`` of size ``n``.

    Parameters
    ----------
    n : int
        State dimension.
    seed : int
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    A, B : ndarray, shape (n, n)
    """
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    q, r = np.linalg.qr(rng.normal(size=(n, n)))
    q = q * np.sign(np.diag(r))
    B = q @ np.diag(rng.uniform(0.5, 2.0, size=n))
    return A, B


def shell_starts(streams: RandomBatch, dim: int, inner: float, outer: float) -> np.ndarray:
    """Starts on a shell around the origin: ``r d``, ``d`` uniform on the unit sphere, ``r ~ U(inner, outer)``.

    Per row, ``Generator.standard_normal(dim)`` (normalized: the direction) then
    ``Generator.random()`` (the radius), each from that row's own stream, so a vector env
    draws exactly the starts of single envs seeded alike. ``dim = 1``: a random sign.

    Parameters
    ----------
    streams : RandomBatch
    dim : int
    inner, outer : float
        Radii, ``0 <= inner <= outer``.

    Returns
    -------
    ndarray, shape (len(streams), dim)
    """
    out = np.empty((len(streams), dim))
    for g, row in zip(streams.generators(), out):
        direction = g.standard_normal(dim)
        length = float(np.linalg.norm(direction))
        radius = inner + (outer - inner) * g.random()
        row[:] = radius * direction / length if length > 0.0 else radius * np.eye(dim)[0]
    return out


def start_shell(owner: str, value: Any) -> tuple[float, float]:
    """``(inner, outer)`` radii of a shell of starts, ``0 <= inner <= outer``, else ``ValueError`` naming the value."""
    radii = bounded_array(owner, "start_radius", value, (2,))
    if not 0.0 <= radii[0] <= radii[1] or radii[1] == 0.0:
        raise ValueError(
            f"{owner}: start_radius must be (inner, outer) with 0 <= inner <= outer and outer > 0, "
            f"got {radii.tolist()}"
        )
    return float(radii[0]), float(radii[1])


class _NIntegratorLevelEnv(NIntegratorEnv):
    """A registered level of :class:`NIntegratorEnv`: its chain length and actuator bound fixed by the class."""

    level_n: int
    level_action_scale: float

    def __init__(
        self,
        a: Sequence[float] | None = None,
        target: Sequence[float] | None = None,
        dt: float = 0.05,
        action_scale: float | Sequence[float] | None = None,
        goal_tolerance: float = 0.05,
        start_spread: float = 1.0,
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        super().__init__(
            n=self.level_n,
            a=a,
            target=target,
            dt=dt,
            action_scale=self.level_action_scale if action_scale is None else action_scale,
            goal_tolerance=goal_tolerance,
            start_spread=start_spread,
            render_mode=render_mode,
            perturbation=perturbation,
        )


_LEVEL_DOC = r"""

    ## Description
    :class:`NIntegratorEnv` (paper eq. ``lin-sys`` / ``n-int``) with ``n = {n}``: a chain of
    {n} integrators, :math:`\dot x_i = x_{{i+1}}`, :math:`\dot x_{n} = \sum_i a_i x_i + u`,
    toward :math:`x^d = [5, 0, \dots, 0]`, stepped exactly (matrix exponential).
    {why}

    ## Action Space
    ``Box(-1, 1, (1,), float32)``; ``u = clip(a, -1, 1) * action_scale`` (default {scale}).

    ## Observation Space
    ``Box(-inf, inf, ({n},), float64)``: the error ``x - x_d`` (state units).

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = ||x - x_d||`` and
    ``error_scale = 5``; no safety constraint.

    ## Starting State
    ``U([-start_spread, start_spread]^{n})`` with ``start_spread = 1``; or
    ``reset(options={{"initial_state": x}})``.

    ## Episode End
    Never terminates; truncated after ``max_episode_steps`` (300 steps = 15 s).

    ## Arguments
    ``gym.make("fts_gym/{name}-v0", a=None, target=None, dt=0.05, action_scale={scale},
    goal_tolerance=0.05, start_spread=1.0, render_mode=None, perturbation=None)``: those of
    :class:`NIntegratorEnv` with ``n`` fixed by the level.

    ## Perturbations
    As :class:`NIntegratorEnv`.

    ## Version History
    * v0: initial version.
    """


class NIntegrator2Env(_NIntegratorLevelEnv):
    __doc__ = (
        "Steer a double integrator to ``x_d = [5, 0]`` under a tight input bound (level n = 2)."
        + _LEVEL_DOC.format(
            n=2,
            name="NIntegrator2",
            scale=2.5,
            why="The bound ``|u| <= 2.5`` (NIntegrator-v0: 20) makes the minimum time at least 45 control\n"
            "    steps on every protocol start (45-69, exact LP bracket); with 20 it would be 18-23.",
        )
    )

    level_n = 2
    level_action_scale = 2.5


class NIntegrator3Env(_NIntegratorLevelEnv):
    __doc__ = (
        "Steer a triple integrator to ``x_d = [5, 0, 0]`` under a tight input bound (level n = 3)."
        + _LEVEL_DOC.format(
            n=3,
            name="NIntegrator3",
            scale=10.0,
            why="The bound ``|u| <= 10`` (NIntegrator-v0: 20) makes the minimum time at least 43 control\n"
            "    steps on every protocol start (43-59, exact LP bracket); with 20 it would be 35-46.",
        )
    )

    level_n = 3
    level_action_scale = 10.0


class NIntegrator6Env(_NIntegratorLevelEnv):
    __doc__ = (
        "Steer a chain of six integrators to ``x_d = [5, 0, ..., 0]`` (level n = 6)."
        + _LEVEL_DOC.format(
            n=6,
            name="NIntegrator6",
            scale=20.0,
            why="NIntegrator-v0's bound ``|u| <= 20``: the minimum time is already past 100 control steps.",
        )
    )

    level_n = 6
    level_action_scale = 20.0


class NIntegratorVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`NIntegratorEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = NIntegratorEnv


class LinearSystemVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`LinearSystemEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = LinearSystemEnv


class NIntegrator2VectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`NIntegrator2Env` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = NIntegrator2Env


class NIntegrator3VectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`NIntegrator3Env` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = NIntegrator3Env


class NIntegrator6VectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`NIntegrator6Env` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = NIntegrator6Env


class LinearSystemSaturatedEnv(LinearSystemEnv):
    r"""Stabilize LinearSystem-v0's saddle at the origin with a tenth of its input, from a shell of starts.

    ## Description
    The plant of :class:`LinearSystemEnv` (Theorem ``FTS Lin Sys``; by default the saddle
    ``A = [[0, 1], [2, -1]]``, ``B = [[1, 0], [0.5, 1]]``, eigenvalues 1 and -2) with three
    changes that make the minimum time at least 51 control steps from every start (exact LP
    bracket on a 16-direction grid at radius 1; 54-231 on the 100 protocol starts): the input
    bound is 1 instead of 10, the control period is 0.01 s instead of 0.05 s, and the starts
    lie on a shell ``1 <= ||x_0|| <= 1.25`` instead of the box ``[-2, 2]^2``. No start set of
    the 0.05 s task reaches 40 steps: in the stable direction the drift alone settles from
    radius ``r`` in ``ln(r / 0.05) / 2`` s (40 steps need ``r >= 2.7``), while the unstable
    mode ``z = 2 x_1 + x_2`` (``z' = z + [2.5, 1] u``) is recoverable only for
    ``|z| < 3.5 U``, so any start set the bound can recover holds starts that settle in fewer
    steps. The shell's outer radius keeps every start recoverable (``|z| <= 2.65 < 3.5``).

    ## Action Space
    ``Box(-1, 1, (n,), float32)``; ``u = clip(a, -1, 1) * action_scale`` (default 1).

    ## Observation Space
    ``Box(-inf, inf, (n,), float64)``: the state ``x`` (the target is the origin).

    ## Rewards
    See :class:`~fts_gym.envs.base.FiniteTimeEnv`, with ``e = ||x||``, ``error_scale = 1``.

    ## Starting State
    ``r d`` with ``d`` uniform on the unit sphere and ``r ~ U(start_radius)``, ``start_radius =
    (1.0, 1.25)`` (:func:`shell_starts`); or ``reset(options={"initial_state": x})``.

    ## Episode End
    Never terminates; truncated after ``max_episode_steps`` (500 steps = 5 s, as LinearSystem-v0).

    ## Arguments
    ``gym.make("fts_gym/LinearSystemSaturated-v0", A=None, B=None, random_system_seed=None, n=None,
    dt=0.01, action_scale=1.0, goal_tolerance=0.05, start_radius=(1.0, 1.25), render_mode=None,
    perturbation=None)``; the others as :class:`LinearSystemEnv` (with another plant, the shell
    may hold starts the bound cannot recover).

    ## Perturbations
    As :class:`LinearSystemEnv`.

    ## Version History
    * v0: initial version.
    """

    start_radius = TaskParameter()
    _start_radius: tuple[float, float]  # the value behind start_radius (set through TaskParameter)

    def __init__(
        self,
        A: Any = None,
        B: Any = None,
        random_system_seed: int | None = None,
        n: int | None = None,
        dt: float = 0.01,
        action_scale: float | Sequence[float] = 1.0,
        goal_tolerance: float = 0.05,
        start_radius: Sequence[float] = (1.0, 1.25),
        render_mode: str | None = None,
        perturbation: Any = None,
    ) -> None:
        inner, outer = start_shell(type(self).__name__, start_radius)
        self.start_radius = (inner, outer)
        super().__init__(
            A=A,
            B=B,
            random_system_seed=random_system_seed,
            n=n,
            dt=dt,
            action_scale=action_scale,
            goal_tolerance=goal_tolerance,
            start_spread=outer,
            render_mode=render_mode,
            perturbation=perturbation,
        )

    def _sample_initial_states(self, streams: RandomBatch) -> np.ndarray:
        inner, outer = self._start_radius
        return shell_starts(streams, self.state_dim, inner, outer)


class LinearSystemSaturatedVectorEnv(FiniteTimeVectorEnv):
    """Native vector env of :class:`LinearSystemSaturatedEnv` (same kwargs), bitwise identical to a ``SyncVectorEnv`` of it."""

    env_class = LinearSystemSaturatedEnv
