"""A guard around a policy under evaluation: every action checked, every call timed.

:class:`CheckedPolicy` wraps any ``PolicyPredictor`` (SB3's ``predict``) for
:func:`~fts_gym.evaluation.rollouts.evaluate`, single env or batched, and raises
:class:`PolicyFault` naming the episode and the step (both counted from 0) when the policy

* raises an exception,
* returns an action of the wrong shape or a non-numeric dtype,
* returns NaN or infinity (in a row of an episode still running), or
* takes longer than ``step_timeout`` seconds for one call (a ``SIGALRM`` timer interrupts
  a call that hangs, where the guard runs in the main thread; elsewhere the time is
  checked when the call returns).

The actions it passes on are the policy's own objects, unchanged, so a guarded policy
gives the same episodes bit for bit. Other attributes (``settling_time_bound``, ``name``)
are those of the wrapped policy.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from typing import Any

import numpy as np

__all__ = ["CheckedPolicy", "PolicyFault"]


class PolicyFault(Exception):
    """A policy under evaluation misbehaved; the message names the episode and the step."""


class _Timeout(BaseException):
    """Raised by the alarm inside a call that took too long (a BaseException: a policy's ``except Exception`` cannot swallow it)."""


class CheckedPolicy:
    """``policy`` with its actions checked and its calls timed (see the module docstring).

    Parameters
    ----------
    policy : PolicyPredictor
        The wrapped policy.
    action_shape : tuple of int
        The env's single action shape.
    first_episode : int
        Index of the first episode the evaluation runs (episode numbers in messages).
    n_episodes : int
        Episodes the evaluation runs (padding rows of a last, smaller batch are ignored).
    batch_size : int, optional
        Episodes per batch of a batched evaluation; ``None`` for one env, one episode at a time.
    step_timeout : float, optional
        Seconds one call may take (``None``: no limit).
    label : str
        The policy's name in messages.
    """

    def __init__(
        self,
        policy: Any,
        action_shape: tuple[int, ...],
        first_episode: int = 0,
        n_episodes: int = 1,
        batch_size: int | None = None,
        step_timeout: float | None = None,
        label: str = "policy",
    ) -> None:
        if step_timeout is not None and not (math.isfinite(step_timeout) and step_timeout > 0):
            raise ValueError(f"step_timeout must be a number of seconds > 0, got {step_timeout!r}")
        self.policy = policy
        self.action_shape = tuple(int(n) for n in action_shape)
        self.batch_size = batch_size
        self.step_timeout = step_timeout
        self.label = label
        self._end = int(first_episode) + int(n_episodes)
        self._next = int(first_episode)
        self._first = int(first_episode)
        self._step = 0
        self._live = np.zeros(0, dtype=bool)

    def __getattr__(self, name: str) -> Any:
        if name == "policy":  # not set yet (unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.policy, name)

    def __repr__(self) -> str:
        return f"CheckedPolicy({self.policy!r})"

    # ------------------------------------------------------------------ bookkeeping
    def _advance(self, episode_start: Any) -> None:
        starts = np.atleast_1d(np.asarray(True if episode_start is None else episode_start, dtype=bool))
        if starts.all():  # a new episode (one env) or a new batch (every row starts)
            rows = starts.size
            count = max(0, min(rows, self._end - self._next))
            self._first, self._next, self._step = self._next, self._next + count, 0
            self._live = np.arange(rows) < count
        else:
            self._step += 1
            self._live &= ~starts

    def _where(self, row: int = 0) -> str:
        return f"episode {self._first + row}, step {self._step}"

    # ------------------------------------------------------------------ the call
    def _call(self, observation: Any, state: Any, episode_start: Any, deterministic: bool) -> Any:
        timeout = self.step_timeout
        use_alarm = timeout is not None and threading.current_thread() is threading.main_thread()
        previous: Any = None
        previous_timer = (0.0, 0.0)
        if use_alarm:

            def alarm(signum: int, frame: Any) -> None:
                raise _Timeout()

            previous = signal.signal(signal.SIGALRM, alarm)
            previous_timer = signal.setitimer(signal.ITIMER_REAL, float(timeout or 0.0))
        start = time.perf_counter()
        try:
            out = self.policy.predict(
                observation, state=state, episode_start=episode_start, deterministic=deterministic
            )
        except _Timeout:
            raise PolicyFault(
                f"{self.label} took longer than --step-timeout {timeout:g} s at {self._where()}"
            ) from None
        except Exception as exc:
            raise PolicyFault(
                f"{self.label} raised {type(exc).__name__} at {self._where()}: {exc}".rstrip(": ")
            ) from None
        finally:
            elapsed = time.perf_counter() - start
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0.0)
                signal.signal(signal.SIGALRM, previous)
                if previous_timer[0] > 0:  # someone else's timer (e.g. a test timeout): give back its time
                    signal.setitimer(
                        signal.ITIMER_REAL, max(previous_timer[0] - elapsed, 1e-6), previous_timer[1]
                    )
        if timeout is not None and elapsed > timeout:  # a call the alarm could not interrupt
            raise PolicyFault(
                f"{self.label} took {elapsed:.3g} s, longer than --step-timeout {timeout:g} s, at {self._where()}"
            )
        return out

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[Any, Any]:
        """The wrapped ``predict``, checked: raises :class:`PolicyFault` instead of returning a bad action."""
        self._advance(episode_start)
        out = self._call(observation, state, episode_start, deterministic)
        if not (isinstance(out, tuple) and len(out) == 2):
            raise PolicyFault(
                f"{self.label}.predict must return (action, state), got {type(out).__name__} at {self._where()}"
            )
        action, new_state = out
        checked = self._check(action)
        return checked, new_state

    def _check(self, action: Any) -> Any:
        try:
            values = np.asarray(action)
        except Exception as exc:  # a ragged list, an object numpy cannot hold
            raise PolicyFault(
                f"{self.label} returned {type(action).__name__} that is not an array ({exc}) at {self._where()}"
            ) from None
        if values.dtype.kind not in "fiu":
            raise PolicyFault(
                f"{self.label} returned an action of dtype {values.dtype} (expected floats) at {self._where()}"
            )
        m = self.action_shape
        if self.batch_size is None:
            allowed = {m, (1, *m)} | ({()} if m == (1,) else set())
        else:
            rows = self._live.size
            allowed = {(rows, *m)} | ({(rows,)} if m == (1,) else set())
        if values.shape not in allowed:
            raise PolicyFault(
                f"{self.label} returned an action of shape {values.shape}; the env expects "
                f"{' or '.join(str(s) for s in sorted(allowed, key=len))} at {self._where()}"
            )
        if self.batch_size is None:
            if not np.all(np.isfinite(values)):
                raise PolicyFault(
                    f"{self.label} returned a non-finite action {values.tolist()} at {self._where()}"
                )
            return action
        flat = values.reshape(values.shape[0], -1)
        bad = ~np.all(np.isfinite(flat), axis=1)
        if np.any(bad & self._live):
            row = int(np.flatnonzero(bad & self._live)[0])
            raise PolicyFault(
                f"{self.label} returned a non-finite action {flat[row].tolist()} at {self._where(row)}"
            )
        if np.any(bad):  # rows of ended or padding episodes: not measured; keep the env finite
            action = np.where(np.isfinite(values), values, 0.0)
        return action
