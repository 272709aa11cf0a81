"""Grid -> batch: one jitted, vmapped solve per chunk of grid points.

The whole grid is flattened to ``N`` points and cut into chunks of ``chunk_size``
points (the last one padded by repeating its final point, so every chunk has the same
shape and the compiled function is reused). Each chunk is one call of a
``jax.vmap``-ped :func:`~stickslip_jax._indicators.classify_point` under
``eqx.filter_jit``; parameter values, protocol numbers and tolerances are traced, so
changing them never recompiles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._indicators import Numerics, Protocol, classify_point
from ._model import PARAMETER_NAMES, Params

__all__ = ["BYTES_PER_POINT", "chunk_size_for", "classify_batch", "iter_chunks", "run_chunks"]

#: Rough device memory per grid point of one chunk (solver state of the two solves,
#: the vmapped while-loop buffers and the outputs), measured on the CPU with the default
#: Tsit5 solver; used to turn a memory budget into a chunk size.
BYTES_PER_POINT: int = 16 * 1024


def chunk_size_for(
    n_points: int,
    chunk_size: int | None,
    memory_budget: float,
    bytes_per_point: int = BYTES_PER_POINT,
) -> int:
    """Points per chunk: ``chunk_size`` when given, else what fits ``memory_budget``."""
    if chunk_size is not None:
        if not (isinstance(chunk_size, int | np.integer) and chunk_size > 0):
            raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
        return int(min(chunk_size, n_points))
    if not (math.isfinite(memory_budget) and memory_budget > 0):
        raise ValueError(f"`memory_budget` must be a positive number of bytes, got {memory_budget!r}.")
    fit = max(1, int(memory_budget // bytes_per_point))
    return int(min(fit, n_points))


@eqx.filter_jit
def classify_batch(params: Params, protocol: Protocol, numerics: Numerics) -> dict:
    """``classify_point`` vmapped over the leading axis of every field of ``params``."""
    return jax.vmap(classify_point, in_axes=(0, None, None))(params, protocol, numerics)


def iter_chunks(n_points: int, chunk_size: int) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` of each chunk of ``range(n_points)``."""
    for start in range(0, n_points, chunk_size):
        yield start, min(start + chunk_size, n_points)


def chunk_params(points: dict[str, np.ndarray], start: int, stop: int, size: int, dtype) -> Params:
    """The parameters of one chunk, padded to ``size`` points."""
    n = stop - start
    fields = {}
    for name in PARAMETER_NAMES:
        vals = points[name][start:stop]
        if n < size:
            vals = np.concatenate([vals, np.repeat(vals[-1:], size - n)])
        fields[name] = jnp.asarray(vals, dtype=dtype)
    return Params(**fields)


def run_chunks(
    points: dict[str, np.ndarray],
    protocol: Protocol,
    numerics: Numerics,
    *,
    chunk_size: int,
    dtype,
    fn: Callable = classify_batch,
    on_chunk: Callable[[int, int], None] | None = None,
) -> dict[str, np.ndarray]:
    """Run ``fn`` over all points chunk by chunk; outputs concatenated as NumPy arrays."""
    n_points = len(points[PARAMETER_NAMES[0]])
    pieces: list[dict] = []
    for start, stop in iter_chunks(n_points, chunk_size):
        params = chunk_params(points, start, stop, chunk_size, dtype)
        out = fn(params, protocol, numerics)
        out = jax.tree_util.tree_map(lambda a, n=stop - start: np.asarray(a)[:n], out)
        pieces.append(out)
        if on_chunk is not None:
            on_chunk(stop - start, n_points)
    return {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}
