"""Grid -> batch: jitted, vmapped solves over chunks of grid points.

The whole grid is flattened to ``N`` points and cut into chunks of ``chunk_size``
points (the last one padded by repeating its final point, so every chunk has the same
shape and the compiled function is reused). A chunk is one call of a ``jax.vmap``-ped
function under ``eqx.filter_jit``; parameter values, protocol numbers and tolerances
are traced, so changing them never recompiles.

``classify_grid`` runs in two passes (:data:`CLASSIFY`), over groups of up to
``SORT_GROUP_CHUNKS`` chunks per local device: first
:func:`~stickslip_jax._indicators.nominal_pass` chunk by chunk, then
:func:`~stickslip_jax._indicators.twin_pass` over the same points **sorted by the
nominal solve's step count**. A vmapped adaptive solve steps every lane until the
slowest one finishes, and the twin solve's step count follows the nominal one's
(correlation 0.98 on the paper's section), so sorted chunks waste fewer lane-steps:
lane utilisation of the twin pass 0.75 -> 0.83 on the section (benchmarks/RESULTS.md,
section A). A point's result does not depend on its chunk (see ``CPU_CHUNK_POINTS``),
so the order changes no result, bit for bit.

With more than one local JAX device, the chunks of a group are shared between all of
them, each chunk computed whole on the first free device (see
:mod:`stickslip_jax._sharding`).

With a store (see :mod:`stickslip_jax._store`), each chunk is written to disk as soon
as its group is done, chunks already in the store are read instead of computed, and in a
multi-process sweep each process computes only the chunks it owns
(``index % process_count == process_index``) and then waits for the others.

Test hook: the environment variable ``STICKSLIP_JAX_TEST_CHUNK_SLEEP`` (seconds, a
float) makes the loop sleep after every stored chunk, so that tests can kill a sweep
between two chunks. It is read only when a store is used and is meant for tests only.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
import time
from collections.abc import Callable, Iterator, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._indicators import (
    STATUS_MEANINGS,
    Numerics,
    Protocol,
    classify_point,
    nominal_pass,
    twin_pass,
)
from ._model import PARAMETER_NAMES, Params
from ._progress import Progress, format_counts
from ._sharding import batch_runner, default_devices

__all__ = [
    "BYTES_PER_POINT",
    "CLASSIFY",
    "CPU_CHUNK_POINTS",
    "FIRST_PASS_SHARE",
    "SORT_GROUP_CHUNKS",
    "TwoPassBatch",
    "chunk_size_for",
    "classify_batch",
    "default_max_chunk_points",
    "iter_chunks",
    "nominal_batch",
    "run_chunks",
    "twin_batch",
]

logger = logging.getLogger("stickslip_jax")

#: Rough device memory per grid point of one chunk (solver state of the two solves,
#: the vmapped while-loop buffers and the outputs), measured on the CPU with the default
#: Tsit5 solver; used to turn a memory budget into a chunk size.
BYTES_PER_POINT: int = 16 * 1024

#: Default cap on the points of one chunk on CPU backends (a chunk runs whole on one
#: device). A vmapped adaptive solve steps every lane until the slowest one finishes,
#: so smaller chunks waste fewer lane-steps, down to where the fixed cost of a loop
#: iteration dominates: on the paper's section (2040 points, 2 cores as 2 XLA CPU
#: devices, two passes, chunk queue) chunks of 64 / 96 / 128 / 192 points took 4.32 /
#: 4.24 / 3.99 / 4.13 s (benchmarks/RESULTS.md, caveats; section 0 for the earlier
#: scheduling). Up to 256 points a point's result is bit for bit independent of its
#: chunk (see ``_solve._q_norm`` for larger ones). Accelerators want large batches, so
#: there only the memory budget limits a chunk.
CPU_CHUNK_POINTS: int = 128

#: Chunks per local device of a group: the chunks of a group are computed together,
#: each pass shared between the devices, and the points of a two-pass sweep
#: (:class:`TwoPassBatch`) are sorted over the whole group for its second pass. More
#: chunks sort better and leave the devices idle less often (every pass of a group
#: ends when its last chunk does); the group's chunks are stored only once its second
#: pass is done, so a killed sweep loses at most one group. The section (2040 points,
#: 16 chunks of 128) is one group; on 2 cores a group of 32 chunks takes about 8 s.
SORT_GROUP_CHUNKS: int = 16

#: Environment variable of the test hook (see the module docstring).
TEST_SLEEP_ENV = "STICKSLIP_JAX_TEST_CHUNK_SLEEP"

#: Seconds between two looks at the store while waiting for other processes.
POLL_INTERVAL: float = 1.0


def chunk_size_for(
    n_points: int,
    chunk_size: int | None,
    memory_budget: float,
    bytes_per_point: int = BYTES_PER_POINT,
    max_points: int | None = None,
) -> int:
    """Points per chunk: ``chunk_size`` when given, else what fits ``memory_budget``
    (bytes per device: each device computes one chunk at a time).

    ``max_points`` caps the default (``None``: :func:`default_max_chunk_points`), and so
    does an equal share of the points between the devices
    (:func:`~stickslip_jax._sharding.default_devices`), so that a small grid still
    keeps every device busy; neither applies to an explicit ``chunk_size``.
    """
    if chunk_size is not None:
        if not (
            isinstance(chunk_size, int | np.integer)
            and not isinstance(chunk_size, bool)
            and chunk_size > 0
        ):
            raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
        return int(min(chunk_size, n_points))
    if not (math.isfinite(memory_budget) and memory_budget > 0):
        raise ValueError(
            f"`memory_budget` must be a positive number of bytes, got {memory_budget!r}."
        )
    fit = max(1, int(memory_budget // bytes_per_point))
    cap = default_max_chunk_points() if max_points is None else max_points
    share = -(-n_points // len(default_devices()))
    return int(min(fit, n_points, cap, share))


def default_max_chunk_points() -> int:
    """The default cap of a chunk: ``CPU_CHUNK_POINTS`` on CPU backends (a chunk runs
    whole on one device), no cap on accelerators (GPU, TPU)."""
    if jax.default_backend() == "cpu":
        return CPU_CHUNK_POINTS
    return 2**62


@eqx.filter_jit
def classify_batch(params: Params, protocol: Protocol, numerics: Numerics) -> dict:
    """``classify_point`` vmapped over the leading axis of every field of ``params``."""
    return jax.vmap(classify_point, in_axes=(0, None, None))(params, protocol, numerics)


@eqx.filter_jit
def nominal_batch(params: Params, protocol: Protocol, numerics: Numerics) -> dict:
    """``nominal_pass`` vmapped over the leading axis of every field of ``params``."""
    return jax.vmap(nominal_pass, in_axes=(0, None, None))(params, protocol, numerics)


@eqx.filter_jit
def twin_batch(inputs: tuple[Params, dict], protocol: Protocol, numerics: Numerics) -> dict:
    """``twin_pass`` vmapped over the leading axis of ``inputs = (params, nominal)``,
    ``nominal`` being the outputs of :func:`nominal_batch` for the same points."""
    params, nominal = inputs
    return jax.vmap(twin_pass, in_axes=(0, 0, None, None))(params, nominal, protocol, numerics)


@dataclasses.dataclass(frozen=True)
class TwoPassBatch:
    """A sweep in two passes over the same points, the second ordered by the first.

    - ``first``: ``(params, protocol, numerics) -> outputs`` (leading axis the batch).
    - ``second``: ``((params, first_outputs), protocol, numerics) -> outputs``.
    - ``order_by``: the output of ``first`` (an integer cost, e.g. step counts) by
      which the points of a group of chunks are sorted before the second pass.
    """

    first: Callable
    second: Callable
    order_by: str


#: ``classify_grid``'s sweep: :func:`nominal_batch`, then :func:`twin_batch` ordered by
#: the nominal solve's accepted steps. Same results as :func:`classify_batch`.
CLASSIFY = TwoPassBatch(nominal_batch, twin_batch, "n_steps")


def iter_chunks(n_points: int, chunk_size: int) -> Iterator[tuple[int, int]]:
    """``(start, stop)`` of each chunk of ``range(n_points)``."""
    for start in range(0, n_points, chunk_size):
        yield start, min(start + chunk_size, n_points)


def chunk_params(points: dict[str, np.ndarray], start: int, stop: int, size: int, dtype) -> Params:
    """The parameters of one chunk, padded to ``size`` points."""
    fields = {}
    for name in PARAMETER_NAMES:
        fields[name] = jnp.asarray(_pad(np.asarray(points[name][start:stop]), size), dtype=dtype)
    return Params(**fields)


class _Outputs:
    """The flat ``(N, ...)`` outputs, filled chunk by chunk, and the status counts."""

    def __init__(self, n_points: int):
        self.n_points = n_points
        self.arrays: dict[str, np.ndarray] | None = None
        self.counts = dict.fromkeys(STATUS_MEANINGS, 0)

    def put(self, start: int, piece: dict[str, np.ndarray], where: str) -> None:
        from ._store import StoreError

        if self.arrays is None:
            self.arrays = {
                k: np.empty((self.n_points, *np.shape(a)[1:]), np.asarray(a).dtype)
                for k, a in piece.items()
            }
        if set(piece) != set(self.arrays):
            raise StoreError(
                f"{where} holds the outputs {sorted(piece)}, expected {sorted(self.arrays)}."
            )
        for k, a in piece.items():
            a = np.asarray(a)
            target = self.arrays[k]
            if a.dtype != target.dtype or a.shape[1:] != target.shape[1:]:
                raise StoreError(
                    f"{where}: output {k!r} is {a.dtype}{list(a.shape[1:])}, expected "
                    f"{target.dtype}{list(target.shape[1:])}."
                )
            target[start : start + len(a)] = a
        if "status" in piece:
            codes = np.bincount(np.asarray(piece["status"], np.int64), minlength=len(self.counts))
            for code, c in enumerate(codes[: len(STATUS_MEANINGS)]):
                self.counts[STATUS_MEANINGS[code]] += int(c)


def _pad(a: np.ndarray, size: int) -> np.ndarray:
    """``a`` padded along its first axis to ``size`` by repeating its last row."""
    n = len(a)
    return a if n >= size else np.concatenate([a, np.repeat(a[-1:], size - n, axis=0)])


def _groups(chunks: list, size: int) -> Iterator[list]:
    for i in range(0, len(chunks), size):
        yield chunks[i : i + size]


def _concat(pieces: list[dict]) -> dict[str, np.ndarray]:
    return {k: np.concatenate([p[k] for p in pieces]) for k in pieces[0]}


def _map_chunks(
    runner, points, bounds, chunk_size, protocol, numerics, dtype, extra=None, on_batch=None
):
    """The outputs of ``runner`` over the chunks ``bounds`` of ``points``, concatenated;
    with ``extra`` (a dict of NumPy arrays over the same points) each chunk's batch is
    ``(params, extra chunk)``. The chunks are handed out to the devices in the order
    given; the result is in the order of the points. ``on_batch(k)``: chunk
    ``bounds[k]`` is done."""
    batches = []
    for s, e in bounds:
        params = chunk_params(points, s, e, chunk_size, dtype)
        if extra is not None:
            params = (params, {k: _pad(v[s:e], chunk_size) for k, v in extra.items()})
        batches.append(params)
    outs = runner.map(batches, protocol, numerics, on_batch=on_batch)
    by_start = sorted(zip(bounds, outs, strict=True), key=lambda x: x[0][0])
    return _concat([{k: v[: e - s] for k, v in o.items()} for (s, e), o in by_start])


#: Share of a point's work counted when its first pass of two is done (progress only).
#: An estimate: on the section a nominal solve takes 2669 steps of one copy, a twin
#: solve 3249 steps of two.
FIRST_PASS_SHARE: float = 0.4


class _GroupProgress:
    """Reports a group's work to ``report(n)`` as its chunks finish, in points: a chunk
    of ``m`` points of the first pass of two counts ``int(FIRST_PASS_SHARE * m)``, the
    second pass the rest, so that the reports of a group add up to its points."""

    def __init__(self, report, n_points: int):
        self.report, self.n, self.sent = report, n_points, 0

    def __call__(self, bounds, share: float, last_pass: bool):
        if self.report is None:
            return None
        pending = len(bounds)

        def on_batch(k):
            nonlocal pending
            pending -= 1
            s, e = bounds[k]
            if last_pass and pending == 0:
                m = self.n - self.sent
            else:
                m = min(int(share * (e - s)), self.n - self.sent)
            self.sent += m
            if m:
                self.report(m)

        return on_batch


def _compute_group(fn, runners, points, bounds, chunk_size, protocol, numerics, dtype, report=None):
    """The outputs of the chunks ``bounds`` (a list of ``(start, stop)``), one dict each.

    A single-pass ``fn`` computes each chunk; a :class:`TwoPassBatch` runs its first
    pass over the chunks, sorts all their points by ``order_by`` (a stable sort) and
    runs the second pass over the sorted points in chunks of ``chunk_size``, the most
    expensive chunk first (so that on several devices the last chunks to start are
    the cheap ones). ``report(n)``: ``n`` more points' worth of work is done (the
    calls of a group add up to its points; see ``FIRST_PASS_SHARE``).
    """
    index = np.concatenate([np.arange(s, e) for s, e in bounds])
    sub = {k: np.asarray(v)[index] for k, v in points.items()}
    n = len(index)
    local = list(iter_chunks(n, chunk_size))
    progress = _GroupProgress(report, n)

    def run(runner, pts, chunks, share, last_pass, extra=None):
        on_batch = progress(chunks, share, last_pass=last_pass)
        return _map_chunks(
            runner, pts, chunks, chunk_size, protocol, numerics, dtype, extra, on_batch
        )

    if not isinstance(fn, TwoPassBatch):
        (runner,) = runners
        out = run(runner, sub, local, 1.0, last_pass=True)
    else:
        first_runner, second_runner = runners
        first = run(first_runner, sub, local, FIRST_PASS_SHARE, last_pass=False)
        order = np.argsort(first[fn.order_by], kind="stable")
        sub = {k: v[order] for k, v in sub.items()}
        first = {k: v[order] for k, v in first.items()}
        # The most expensive chunk first.
        second = run(
            second_runner, sub, local[::-1], 1.0 - FIRST_PASS_SHARE, last_pass=True, extra=first
        )
        out = {}
        for k, v in second.items():
            out[k] = np.empty_like(v)
            out[k][order] = v
    pieces, at = [], 0
    for s, e in bounds:
        pieces.append({k: v[at : at + e - s] for k, v in out.items()})
        at += e - s
    return pieces


def _chunk_points(points, grid, start, stop):
    return {name: points[name][start:stop] for name in grid.axes}


def run_chunks(
    points: dict[str, np.ndarray],
    protocol: Protocol,
    numerics: Numerics,
    *,
    chunk_size: int,
    dtype,
    fn: Callable | TwoPassBatch = CLASSIFY,
    on_chunk: Callable[[int, int], None] | None = None,
    grid=None,
    store=None,
    process_index: int | None = None,
    process_count: int | None = None,
    wait: float | None = None,
    devices: Sequence[jax.Device] | None = None,
) -> dict[str, np.ndarray]:
    """Run ``fn`` over all points chunk by chunk; outputs concatenated as NumPy arrays.

    - ``fn``: a batch function ``(params, protocol, numerics) -> outputs``, or a
      :class:`TwoPassBatch` (default :data:`CLASSIFY`), run over groups of
      ``SORT_GROUP_CHUNKS`` chunks per device.
    - ``on_chunk(n, total)`` is called as work finishes, ``n`` points' worth at a time
      (per chunk of each pass, see ``FIRST_PASS_SHARE``; the calls add up to the
      points computed, and a chunk read from the store counts whole); a
      :class:`~stickslip_jax._progress.Progress` also gets ``start`` and ``finish``.
    - ``store`` (a directory; needs ``grid``, the :class:`~stickslip_jax._grid.Grid` of
      ``points``): stream chunks to disk and resume from it.
    - ``process_index`` / ``process_count``: this process computes the chunks ``i`` with
      ``i % process_count == process_index`` (default: ``jax.process_index()`` /
      ``jax.process_count()``), then waits up to ``wait`` seconds (``None``: until
      they are there) for the other chunks.
    - ``devices``: the devices the chunks are shared between (default
      :func:`~stickslip_jax._sharding.default_devices`: all local ones, or the one of
      ``jax.default_device``).
    """
    n_points = len(points[PARAMETER_NAMES[0]])
    fns = (fn.first, fn.second) if isinstance(fn, TwoPassBatch) else (fn,)
    runners = tuple(batch_runner(f, devices) for f in fns)
    group_chunks = SORT_GROUP_CHUNKS * runners[0].n_devices

    def report(m):
        if on_chunk is not None:
            on_chunk(m, n_points)

    def compute(bounds):
        return _compute_group(
            fn, runners, points, bounds, chunk_size, protocol, numerics, dtype, report=report
        )

    if store is None:
        if process_index is not None or process_count is not None or wait is not None:
            raise ValueError(
                "`process_index`, `process_count` and `wait` split a sweep between "
                "processes through a store; give `store=` as well."
            )
        outputs = _Outputs(n_points)
        for group in _groups(list(iter_chunks(n_points, chunk_size)), group_chunks):
            for (start, _), piece in zip(group, compute(group), strict=True):
                outputs.put(start, piece, "chunk")
        if isinstance(on_chunk, Progress) and "status" in (outputs.arrays or {}):
            on_chunk.finish(f"{n_points} points: {format_counts(outputs.counts)}")
        assert outputs.arrays is not None
        return outputs.arrays
    return _run_with_store(
        points,
        protocol,
        numerics,
        chunk_size=chunk_size,
        dtype=dtype,
        fn=fn,
        on_chunk=on_chunk,
        grid=grid,
        store=store,
        process_index=process_index,
        process_count=process_count,
        wait=wait,
        compute=compute,
        group_chunks=group_chunks,
    )


def _process_split(process_index, process_count) -> tuple[int, int]:
    count = jax.process_count() if process_count is None else process_count
    index = jax.process_index() if process_index is None else process_index
    for name, v in (("process_count", count), ("process_index", index)):
        if not (isinstance(v, int | np.integer) and not isinstance(v, bool)):
            raise ValueError(f"`{name}` must be an integer, got {v!r}.")
    if count < 1:
        raise ValueError(f"`process_count` must be at least 1, got {count!r}.")
    if not 0 <= index < count:
        raise ValueError(
            f"`process_index` must lie in 0 .. process_count - 1 = {count - 1}, got {index!r}."
        )
    return int(index), int(count)


def _run_with_store(
    points,
    protocol,
    numerics,
    *,
    chunk_size,
    dtype,
    fn,
    on_chunk,
    grid,
    store,
    process_index,
    process_count,
    wait,
    compute,
    group_chunks,
) -> dict[str, np.ndarray]:
    from ._store import ChunkStore, StoreIncompleteError, sweep_config

    if grid is None:
        raise ValueError("a store needs the grid of the points (`grid=`).")
    if fn is not CLASSIFY:
        raise ValueError("stores hold classify_grid sweeps only.")
    if wait is not None and not (isinstance(wait, int | float) and wait >= 0):
        raise ValueError(f"`wait` must be a non-negative number of seconds or None, got {wait!r}.")
    index, count = _process_split(process_index, process_count)
    config = sweep_config(grid, protocol, numerics, dtype, chunk_size, "classify_grid")
    st = ChunkStore(store, config)
    n_points, n_chunks = st.n_points, st.n_chunks
    sleep = float(os.environ.get(TEST_SLEEP_ENV, "0") or 0)
    outputs = _Outputs(n_points)
    loaded: set[int] = set()

    def load(i: int) -> None:
        start, stop = st.bounds(i)
        piece, _ = st.load(i, _chunk_points(points, grid, start, stop))
        outputs.put(start, piece, f"chunk file {str(st.chunk_path(i))!r}")
        loaded.add(i)

    for i in sorted(st.present()):
        load(i)
    mine = [i for i in range(n_chunks) if i % count == index]
    todo = [i for i in mine if i not in loaded]
    where = f"store {str(st.path)!r}" + (f", process {index} of {count}" if count > 1 else "")
    logger.info(
        "%s: %d of %d chunks already stored, %d to compute here",
        where,
        len(loaded),
        n_chunks,
        len(todo),
    )
    bar = on_chunk if isinstance(on_chunk, Progress) else None
    if bar is not None:
        mine_points = sum(st.bounds(i)[1] - st.bounds(i)[0] for i in mine)
        done_points = mine_points - sum(st.bounds(i)[1] - st.bounds(i)[0] for i in todo)
        if count > 1:
            bar.label = f"{bar.label} process {index}/{count}"
        bar.start(mine_points, initial=done_points)
    computed = 0
    if todo:
        st.prepare_writes()
    for group in _groups(todo, group_chunks):
        fresh = []
        for i in group:
            if st.has(i):  # written meanwhile by another process
                load(i)
                if on_chunk is not None:
                    start, stop = st.bounds(i)
                    on_chunk(stop - start, n_points)
            else:
                fresh.append(i)
        if not fresh:
            continue
        bounds = [st.bounds(i) for i in fresh]
        for i, (start, stop), piece in zip(fresh, bounds, compute(bounds), strict=True):
            counts = dict.fromkeys(STATUS_MEANINGS, 0)
            if "status" in piece:
                codes = np.bincount(np.asarray(piece["status"], np.int64), minlength=len(counts))
                counts = {STATUS_MEANINGS[c]: int(v) for c, v in enumerate(codes[: len(counts)])}
            st.write(
                i,
                piece,
                _chunk_points(points, grid, start, stop),
                process_index=index,
                status_counts=counts,
            )
            outputs.put(start, piece, f"chunk {i}")
            loaded.add(i)
            computed += 1
            if sleep > 0:
                time.sleep(sleep)

    # Chunks of other processes (or written meanwhile): wait for them.
    deadline = None if wait is None else time.monotonic() + float(wait)
    last_note = time.monotonic()
    while True:
        present = st.present()
        for i in sorted(present - loaded):
            load(i)
        missing = sorted(set(range(n_chunks)) - loaded)
        if not missing:
            break
        if count == 1:  # cannot happen unless files vanished under us
            raise StoreIncompleteError(f"{where}: chunks {missing[:20]} disappeared.")
        if deadline is not None and time.monotonic() >= deadline:
            shown = ", ".join(map(str, missing[:20])) + (", ..." if len(missing) > 20 else "")
            raise StoreIncompleteError(
                f"{where}: this process's {len(mine)} chunks are stored ({computed} computed "
                f"in this call), but {len(missing)} chunk(s) of other processes are still "
                f"missing after waiting {wait} s ({shown}). Call again later, or call "
                "classify_grid with process_count=1 (or combine_store(path)) once they "
                "are done; process_count=1 also computes chunks whose owners died."
            )
        if time.monotonic() - last_note >= 60:
            logger.info("%s: waiting for %d chunk(s) of other processes", where, len(missing))
            last_note = time.monotonic()
        time.sleep(POLL_INTERVAL)

    summary = (
        f"{n_points} points: {format_counts(outputs.counts)}; {computed} chunk(s) computed "
        f"in this call, {n_chunks - computed} read from the store"
    )
    logger.info("%s: %s", where, summary)
    if bar is not None:
        bar.finish(summary)
    assert outputs.arrays is not None
    return outputs.arrays
