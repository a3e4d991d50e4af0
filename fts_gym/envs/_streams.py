"""Per-sub-env random streams: each sub-env's own ``numpy.random.Generator``, drawn row by row.

A vector env must draw sub-env ``i``'s episodes from the same stream as a
single env seeded alike (``seed + i``): Gymnasium's ``np_random``. Every draw
here is a call of that sub-env's own Generator (``random``, ``normal``, ...),
so the bits equal a single env's by construction. :class:`Streams` holds the
generators of a vector env's sub-envs; :class:`RandomBatch` is the view an
initial-state sampler draws from (a single env passes its ``np_random``).

An earlier version re-implemented PCG64's step on ``uint64`` arrays for large
batches. It had to buy at least 15% of a target ratio to stay; at N = 4096
``fts-gym bench`` measured episodes' env-steps per second 0.92-1.13 times those
of calling each Generator for the two envs near their vector target (obstacle,
unicycle) and 1.00-1.17 for the three far past theirs, so it was dropped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

#: What :meth:`Streams.snapshot` returns: the indices, their Generators and those Generators' states.
Snapshot = tuple[np.ndarray, list[np.random.Generator], list[Mapping[str, Any]]]


class Streams:
    """The random streams of ``n`` sub-envs: one ``numpy.random.Generator`` each.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One generator per sub-env (``gymnasium.utils.seeding.np_random``, or any
        other Generator: draws only ever call its methods).
    """

    def __init__(self, generators: Sequence[np.random.Generator]) -> None:
        self._generators = list(generators)

    def reseed(self, i: int, generator: np.random.Generator) -> None:
        """Replace sub-env ``i``'s stream.

        Raises
        ------
        TypeError
            If ``generator`` is not a ``numpy.random.Generator``.
        """
        if not isinstance(generator, np.random.Generator):
            raise TypeError(f"Streams: generator must be a numpy Generator, got {generator!r}")
        self._generators[i] = generator

    def snapshot(self, indices: Sequence[int] | np.ndarray) -> Snapshot:
        """The current state of the streams ``indices``, for :meth:`restore` (a reset that may fail)."""
        indices = np.asarray(indices, dtype=np.intp)
        generators = self.generators(indices)
        return indices, generators, [g.bit_generator.state for g in generators]

    def restore(self, snapshot: Snapshot) -> None:
        """Put the streams back as :meth:`snapshot` found them (Generators and their states)."""
        indices, generators, states = snapshot
        for i, g, state in zip(indices.tolist(), generators, states):
            g.bit_generator.state = state
            self._generators[i] = g

    def generators(self, indices: Sequence[int] | np.ndarray) -> list[np.random.Generator]:
        """The Generators of ``indices``, in that order."""
        return [self._generators[i] for i in np.asarray(indices, dtype=np.intp).tolist()]

    def uniform(self, indices: Sequence[int] | np.ndarray, count: int) -> np.ndarray:
        """``count`` draws of ``Generator.random()`` from each stream in ``indices``, shape ``(len(indices), count)``.

        Row ``r`` is ``generators[indices[r]].random(count)``. ``indices`` must be
        distinct (one row per stream: a stream's draws follow each other within its row).
        """
        generators = self.generators(indices)
        out = np.empty((len(generators), count))
        for g, row in zip(generators, out):
            g.random(out=row)
        return out


class RandomBatch:
    """The streams of the episodes being started: what an initial-state sampler draws from.

    Row ``r`` draws from stream ``indices[r]`` of ``streams``. A single env passes
    :meth:`of` its ``np_random``; a vector env the sub-envs it resets.

    Parameters
    ----------
    streams : Streams
        The streams drawn from.
    indices : array_like of int
        The stream of each row (distinct).
    """

    def __init__(self, streams: Streams, indices: Sequence[int] | np.ndarray) -> None:
        self._streams = streams
        self._indices = np.asarray(indices, dtype=np.intp)

    @classmethod
    def of(cls, generator: np.random.Generator) -> RandomBatch:
        """One episode drawn from ``generator``."""
        return cls(Streams([generator]), np.zeros(1, dtype=np.intp))

    def __len__(self) -> int:
        return len(self._indices)

    def uniform(self, count: int) -> np.ndarray:
        """``Generator.random(count)`` of every row, shape ``(len(self), count)``."""
        return self._streams.uniform(self._indices, count)

    def generators(self) -> list[np.random.Generator]:
        """Every row's Generator, for draws of other distributions."""
        return self._streams.generators(self._indices)

    def subset(self, rows: Sequence[int] | np.ndarray) -> RandomBatch:
        """The rows ``rows`` only (e.g. the rejected draws of a rejection sampler)."""
        return RandomBatch(self._streams, self._indices[np.asarray(rows, dtype=np.intp)])
