"""Per-sub-env random streams that a vector env can draw from in one batch.

A vector env must draw sub-env ``i``'s episodes from the same stream as a
single env seeded alike (``seed + i``): NumPy's PCG64 behind Gymnasium's
``np_random``. Calling thousands of separate generators costs about half a
microsecond each, which dominated a vector env whose sub-envs all reset
together. :class:`Streams` keeps every sub-env's PCG64 state in ``uint64``
arrays as well, and advances many of them at once with array arithmetic,
reproducing ``Generator.random`` bit for bit. Small batches, and draws of
any other distribution, go through the sub-env's own ``Generator``; a
stream's state moves between the two representations only when the path
changes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

_MASK64 = (1 << 64) - 1
# PCG64's 128-bit LCG multiplier (numpy/random/src/pcg64/pcg64.h), as 64-bit halves
# and the 32-bit halves of its low word (for the high word of a 64 x 64 product).
_MULT = 0x2360ED051FC65DA44385DF649FCCF645
_MULT_HI = np.uint64(_MULT >> 64)
_MULT_LO = np.uint64(_MULT & _MASK64)
_MULT_LO_HI32 = np.uint64((_MULT & _MASK64) >> 32)
_MULT_LO_LO32 = np.uint64(_MULT & 0xFFFFFFFF)
_LOW32 = np.uint64(0xFFFFFFFF)
_U32, _U11, _U58, _U64 = np.uint64(32), np.uint64(11), np.uint64(58), np.uint64(64)
_DOUBLE_UNIT = 1.0 / 9007199254740992.0  # 2**-53, as in numpy's next_double

#: Batches at least this large are drawn with array arithmetic; smaller ones call each Generator.
ARRAY_DRAW_MIN = 128


def _mulhi_by_mult_lo(a: np.ndarray) -> np.ndarray:
    """High 64 bits of ``a * _MULT_LO`` (a 64 x 64 -> 128-bit product) from 32-bit limbs."""
    a_lo, a_hi = a & _LOW32, a >> _U32
    p00, p01 = a_lo * _MULT_LO_LO32, a_lo * _MULT_LO_HI32
    p10, p11 = a_hi * _MULT_LO_LO32, a_hi * _MULT_LO_HI32
    middle = (p00 >> _U32) + (p01 & _LOW32) + (p10 & _LOW32)
    return p11 + (p01 >> _U32) + (p10 >> _U32) + (middle >> _U32)


def pcg64_next_uint64(
    state_hi: np.ndarray, state_lo: np.ndarray, inc_hi: np.ndarray, inc_lo: np.ndarray
) -> tuple[np.ndarray, ...]:
    """One PCG64 (XSL-RR 128/64) step of many streams at once.

    ``state = state * MULT + inc (mod 2**128)``, then the output is
    ``rotr64(hi ^ lo, hi >> 58)`` of the new state, as ``pcg64_random_r`` does.

    Returns
    -------
    tuple of ndarray
        The outputs (``uint64``) and the new state's high and low words.
    """
    with np.errstate(over="ignore"):
        product_lo = state_lo * _MULT_LO
        product_hi = state_hi * _MULT_LO + state_lo * _MULT_HI + _mulhi_by_mult_lo(state_lo)
        new_lo = product_lo + inc_lo
        new_hi = product_hi + inc_hi + (new_lo < product_lo).astype(np.uint64)
    xored = new_hi ^ new_lo
    rotation = new_hi >> _U58
    output = (xored >> rotation) | (xored << ((_U64 - rotation) & np.uint64(63)))
    return output, new_hi, new_lo


class Streams:
    """The random streams of ``n`` sub-envs: one ``numpy.random.Generator`` (PCG64) each.

    Parameters
    ----------
    generators : sequence of numpy.random.Generator
        One generator per sub-env (``gymnasium.utils.seeding.np_random``: PCG64,
        the bit generator drawn on arrays; others are always called directly).
    """

    def __init__(self, generators: Sequence[np.random.Generator]) -> None:
        self._generators = list(generators)
        # Where each stream's current state lives: its Generator (False) or the arrays (True).
        self._in_arrays = np.zeros(len(self._generators), dtype=bool)
        self._words: tuple[np.ndarray, ...] | None = (
            None  # state hi, state lo, inc hi, inc lo; made on first use
        )

    def reseed(self, i: int, generator: np.random.Generator) -> None:
        """Replace sub-env ``i``'s stream."""
        if not isinstance(generator, np.random.Generator):
            raise TypeError(f"Streams: expected a numpy Generator, got {generator!r}")
        self._generators[i] = generator
        self._in_arrays[i] = False

    def snapshot(
        self, indices: Sequence[int] | np.ndarray
    ) -> tuple[np.ndarray, list[np.random.Generator], list[Mapping[str, Any]]]:
        """The current state of the streams ``indices``, for :meth:`restore` (a reset that may fail)."""
        indices = np.asarray(indices, dtype=np.intp)
        generators = self.generators(indices)
        return indices, generators, [g.bit_generator.state for g in generators]

    def restore(
        self, snapshot: tuple[np.ndarray, list[np.random.Generator], list[Mapping[str, Any]]]
    ) -> None:
        """Put the streams back as :meth:`snapshot` found them."""
        indices, generators, states = snapshot
        for i, g, state in zip(indices.tolist(), generators, states):
            g.bit_generator.state = state
            self._generators[i] = g
        self._in_arrays[indices] = False

    def generators(self, indices: Sequence[int] | np.ndarray) -> list[np.random.Generator]:
        """The Generators of ``indices``, current (for draws other than :meth:`uniform`)."""
        indices = np.asarray(indices, dtype=np.intp)
        moved = indices[self._in_arrays[indices]]
        if moved.size:
            hi, lo, inc_hi, inc_lo = self._words  # type: ignore[misc]
        for i in moved.tolist():
            bit_generator = self._generators[i].bit_generator
            state = bit_generator.state
            state["state"] = {
                "state": (int(hi[i]) << 64) | int(lo[i]),
                "inc": (int(inc_hi[i]) << 64) | int(inc_lo[i]),
            }
            bit_generator.state = state  # keeps has_uint32 / uinteger, which next_double does not touch
        self._in_arrays[moved] = False
        return [self._generators[i] for i in indices.tolist()]

    def uniform(self, indices: Sequence[int] | np.ndarray, count: int) -> np.ndarray:
        """``count`` draws of ``Generator.random()`` from each stream in ``indices``, shape ``(len(indices), count)``.

        Bitwise equal to ``[g.random(count) for g in generators]``; large batches
        are computed with array arithmetic. ``indices`` must be distinct (one row
        per stream: a stream's draws follow each other within its row).
        """
        indices = np.asarray(indices, dtype=np.intp)
        fresh = indices[~self._in_arrays[indices]]
        if len(indices) < ARRAY_DRAW_MIN or not all(_is_pcg64(self._generators[i]) for i in fresh.tolist()):
            out = np.empty((len(indices), count))
            for g, row in zip(self.generators(indices), out):
                g.random(out=row)
            return out
        return self._array_uniform(indices, fresh, count)

    def _array_uniform(self, indices: np.ndarray, fresh: np.ndarray, count: int) -> np.ndarray:
        """:meth:`uniform` on the arrays (``fresh``: the streams whose state is still in their Generator)."""
        if self._words is None:
            self._words = tuple(np.zeros(len(self._generators), dtype=np.uint64) for _ in range(4))
        hi_all, lo_all, inc_hi_all, inc_lo_all = self._words
        for i in fresh.tolist():
            state = self._generators[i].bit_generator.state["state"]
            hi_all[i], lo_all[i] = state["state"] >> 64, state["state"] & _MASK64
            inc_hi_all[i], inc_lo_all[i] = state["inc"] >> 64, state["inc"] & _MASK64
        self._in_arrays[fresh] = True
        hi, lo, inc_hi, inc_lo = hi_all[indices], lo_all[indices], inc_hi_all[indices], inc_lo_all[indices]
        out = np.empty((count, len(indices)))
        for j in range(count):
            raw, hi, lo = pcg64_next_uint64(hi, lo, inc_hi, inc_lo)
            out[j] = (raw >> _U11).astype(np.float64) * _DOUBLE_UNIT
        hi_all[indices], lo_all[indices] = hi, lo
        return out.T


def _is_pcg64(generator: np.random.Generator) -> bool:
    # Only PCG64 (Gymnasium's np_random) has an array version; any other generator is called directly.
    return type(generator.bit_generator) is np.random.PCG64


def self_check() -> None:
    """Compare the array PCG64 with NumPy's own, through a state round trip; raise if they differ.

    Run once at import: :class:`Streams` re-implements PCG64's step and reads
    and writes the bit generator's state dict, so a NumPy release that changed
    either would otherwise give silently different episodes. This makes it fail
    loudly instead, at ``import fts_gym``.

    Raises
    ------
    RuntimeError
        If the arrays' draws, or a Generator's draws after the state is written
        back, differ from NumPy's.
    """
    seeds = [0, 1, 2**32 + 5, 2**127 + 3]
    mine = Streams([np.random.Generator(np.random.PCG64(s)) for s in seeds])
    numpy_own = [np.random.Generator(np.random.PCG64(s)) for s in seeds]
    indices = np.arange(len(seeds))
    try:
        drawn = mine._array_uniform(indices, indices, 3)  # the array path, whatever the batch size
        expected = np.array([g.random(3) for g in numpy_own])
        written_back = np.array([g.random(2) for g in mine.generators(indices)])
        same = np.array_equal(drawn, expected) and np.array_equal(
            written_back, np.array([g.random(2) for g in numpy_own])
        )
    except (KeyError, TypeError, ValueError) as exc:  # a changed state layout
        raise RuntimeError(
            f"fts_gym.envs._streams: NumPy {np.__version__}'s PCG64 state layout changed ({exc!r}); "
            "the batched streams must be updated before the vector envs can reproduce single envs"
        ) from exc
    if not same:
        raise RuntimeError(
            f"fts_gym.envs._streams: the batched PCG64 no longer matches NumPy {np.__version__}'s "
            "Generator.random; the vector envs would not reproduce single envs. Update _streams.py "
            "(or set ARRAY_DRAW_MIN to a huge value to draw from each Generator)"
        )


self_check()


class RandomBatch:
    """The streams of the episodes being started: what an initial-state sampler draws from.

    Row ``r`` draws from stream ``indices[r]`` of ``streams``. A single env passes
    :meth:`of` its ``np_random``; a vector env the sub-envs it resets.
    """

    def __init__(self, streams: Streams, indices: np.ndarray) -> None:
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
