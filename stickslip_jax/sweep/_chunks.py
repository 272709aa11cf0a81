"""Chunk bookkeeping: the chunks of a flat grid, their padded values, groups of chunks,
and the flat outputs filled chunk by chunk with their status counts."""

from __future__ import annotations

from collections.abc import Iterator

import jax.numpy as jnp
import numpy as np

from ..numerics import STATUS_MEANINGS

__all__ = ["Outputs", "chunk_values", "concat", "groups", "iter_chunks", "pad", "status_counts"]


def iter_chunks(n_points: int, chunk_size: int) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` of each chunk of ``range(n_points)``."""
    for start in range(0, n_points, chunk_size):
        yield start, min(start + chunk_size, n_points)


def chunk_values(points: dict[str, np.ndarray], start: int, stop: int, size: int, dtype) -> dict:
    """The parameter values of one chunk, each padded to ``size`` points."""
    return {
        name: jnp.asarray(pad(np.asarray(v[start:stop]), size), dtype=dtype)
        for name, v in points.items()
    }


class Outputs:
    """The flat ``(N, ...)`` outputs, filled chunk by chunk, and the status counts.

    ``put`` raises ``error`` (a ``ValueError`` subclass) naming ``where`` when a piece
    does not fit the outputs so far (e.g. a damaged store chunk).
    """

    def __init__(self, n_points: int, error: type[ValueError] = ValueError):
        self.n_points = n_points
        self.error = error
        self.arrays: dict[str, np.ndarray] | None = None
        self.counts = dict.fromkeys(STATUS_MEANINGS, 0)

    def put(self, start: int, piece: dict[str, np.ndarray], where: str) -> None:
        if self.arrays is None:
            self.arrays = {
                k: np.empty((self.n_points, *np.shape(a)[1:]), np.asarray(a).dtype)
                for k, a in piece.items()
            }
        if set(piece) != set(self.arrays):
            raise self.error(
                f"{where} holds the outputs {sorted(piece)}, expected {sorted(self.arrays)}."
            )
        for k, a in piece.items():
            a = np.asarray(a)
            target = self.arrays[k]
            if a.dtype != target.dtype or a.shape[1:] != target.shape[1:]:
                raise self.error(
                    f"{where}: output {k!r} is {a.dtype}{list(a.shape[1:])}, expected "
                    f"{target.dtype}{list(target.shape[1:])}."
                )
            target[start : start + len(a)] = a
        if "status" in piece:
            for name, c in status_counts(piece["status"]).items():
                self.counts[name] += c


def status_counts(status) -> dict[str, int]:
    """Points per status flag (``STATUS_MEANINGS``)."""
    codes = np.bincount(np.asarray(status, np.int64), minlength=len(STATUS_MEANINGS))
    return {STATUS_MEANINGS[c]: int(v) for c, v in enumerate(codes[: len(STATUS_MEANINGS)])}


def pad(a: np.ndarray, size: int) -> np.ndarray:
    """``a`` padded along its first axis to ``size`` by repeating its last row."""
    n = len(a)
    return a if n >= size else np.concatenate([a, np.repeat(a[-1:], size - n, axis=0)])


def groups(chunks: list, size: int) -> Iterator[list]:
    """``chunks`` in consecutive groups of ``size``."""
    for i in range(0, len(chunks), size):
        yield chunks[i : i + size]


def concat(pieces: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
