"""Grid -> batch: jitted, vmapped solves over chunks of grid points.

The whole grid is flattened to ``N`` points and cut into chunks of ``chunk_size``
points (the last one padded by repeating its final point, so every chunk has the same
shape and the compiled function is reused). A chunk is one call of a ``jax.vmap``-ped
function under ``eqx.filter_jit`` of ``(values, template, protocol, numerics)``:
``values`` maps every parameter name of the system to a ``(chunk,)`` array, and each
lane rebuilds its system from the ``template`` (see
:func:`~stickslip_jax.sweep.template_of`); parameter values, protocol numbers and
tolerances are traced, so changing them never recompiles.

``classify_grid`` runs in two passes over groups of up to ``SORT_GROUP_CHUNKS`` chunks
per local device: first :func:`~stickslip_jax.indicators.nominal_pass` of every point,
then :func:`~stickslip_jax.indicators.twin_pass` over the same points **sorted by the
nominal solve's step count** (the twin solve's cost follows the nominal one's). By
default (:data:`~stickslip_jax.sweep.CLASSIFY_QUEUED`) each pass is one queue of solves
per device, the twin queue most expensive first by the nominal solve's ``twin_cost``
(its accepted steps plus three times its rejected ones: correlation 0.993 with the
twin's steps on the paper's section; ``_passes.py``; :func:`_queued_group`),
and all devices run one program (``_devices.sharded_call``). With ``queue=False``
(:data:`~stickslip_jax.sweep.CLASSIFY`) the passes run chunk by chunk: a vmapped
adaptive solve steps every lane until the slowest one finishes, and sorted chunks waste
fewer lane-steps (utilisation of the twin pass 0.75 -> 0.83, benchmarks/RESULTS.md,
section A); the chunks of a group are shared between the devices, each computed whole
on the first free one (``_devices.BatchRunner``). A point's result does not depend on
its chunk or lanes (see ``CPU_CHUNK_POINTS``), so the order changes no result, bit for
bit.

Streaming the chunks to a store is ``stickslip_jax.io``'s part (:func:`compute_group`
is its entry point).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import jax
import numpy as np

from . import _passes
from ._chunks import Outputs, chunk_values, concat, groups, iter_chunks, pad
from ._devices import batch_runner, default_devices, sharded_call
from ._passes import QueueBatch, TwoPassBatch
from ._progress import Progress, format_counts

__all__ = [
    "BYTES_PER_POINT",
    "CPU_CHUNK_POINTS",
    "FIRST_PASS_SHARE",
    "MIN_CHUNK_POINTS",
    "SORT_GROUP_CHUNKS",
    "Sweep",
    "chunk_size_for",
    "compute_group",
    "default_max_chunk_points",
    "run_chunks",
]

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

#: The fewest points of a default chunk (unless the memory budget fits fewer): every
#: grid of up to this many points per device shares one compiled sweep (a notebook's
#: single points and small grids compile once), and a lane without a point costs only
#: its share of the vectorised step (an idle lane of the queue takes no steps).
MIN_CHUNK_POINTS: int = 8

#: Chunks per local device of a group: the chunks of a group are computed together,
#: each pass shared between the devices, and the points of a two-pass sweep
#: (:class:`TwoPassBatch`) are sorted over the whole group for its second pass. More
#: chunks sort better and leave the devices idle less often (every pass of a group
#: ends when its last chunk does); the group's chunks are stored only once its second
#: pass is done, so a killed sweep loses at most one group. The section (2040 points,
#: 16 chunks of 128) is one group; on 2 cores a group of 32 chunks takes about 8 s.
SORT_GROUP_CHUNKS: int = 16


def chunk_size_for(
    n_points: int,
    chunk_size: int | None,
    memory_budget: float,
    bytes_per_point: int = BYTES_PER_POINT,
    max_points: int | None = None,
) -> int:
    """Points per chunk: ``chunk_size`` when given (at most the grid's points or
    :data:`MIN_CHUNK_POINTS`, whichever is more, so that grids of up to that many points
    share one compiled shape, as with the default), else what fits ``memory_budget``
    (bytes per device: each device computes one chunk at a time).

    ``max_points`` caps the default (``None``: :func:`default_max_chunk_points`), and so
    does an equal share of the points between the devices
    (:func:`~stickslip_jax.sweep.default_devices`), rounded up to a power of two and at
    least :data:`MIN_CHUNK_POINTS`; neither applies to an explicit ``chunk_size``. The
    share keeps a grid from landing in one chunk (the queue deals the points to all
    devices in turn whatever the chunk size; in chunks, ``queue=False``, a grid just
    above a power of two, or of fewer than ``MIN_CHUNK_POINTS`` per device, may leave a
    device without one). The rounding and the minimum are there because the compiled
    programs' shapes follow the chunk size: grids of similar sizes (40, 44 or 48
    points; any grid of up to 8 points per device) share one compilation instead of
    compiling again (about 8 s each on the paper's system; a padded lane costs a lane's
    work: up to 1.26x the run of a small grid, and a single point 0.09 -> 0.13 s on 8
    lanes, measured; benchmarks/RESULTS.md, sections X and Y).
    """
    if chunk_size is not None:
        if not (
            isinstance(chunk_size, int | np.integer)
            and not isinstance(chunk_size, bool)
            and chunk_size > 0
        ):
            raise ValueError(f"`chunk_size` must be a positive integer, got {chunk_size!r}.")
        return int(min(chunk_size, max(n_points, MIN_CHUNK_POINTS)))
    if not (math.isfinite(memory_budget) and memory_budget > 0):
        raise ValueError(
            f"`memory_budget` must be a positive number of bytes, got {memory_budget!r}."
        )
    fit = max(1, int(memory_budget // bytes_per_point))
    cap = default_max_chunk_points() if max_points is None else max_points
    share = -(-n_points // len(default_devices()))
    return int(min(fit, cap, max(MIN_CHUNK_POINTS, _power_of_two_at_least(share))))


def _power_of_two_at_least(n: int) -> int:
    """The smallest power of two ``>= n`` (1 for ``n <= 1``)."""
    return 1 << max(int(n) - 1, 0).bit_length()


def default_max_chunk_points() -> int:
    """The default cap of a chunk: ``CPU_CHUNK_POINTS`` on CPU backends (a chunk runs
    whole on one device), no cap on accelerators (GPU, TPU)."""
    if jax.default_backend() == "cpu":
        return CPU_CHUNK_POINTS
    return 2**62


def _map_chunks(runner, points, bounds, chunk_size, context, dtype, extra=None, on_batch=None):
    """The outputs of ``runner`` over the chunks ``bounds`` of ``points``, concatenated;
    with ``extra`` (a dict of NumPy arrays over the same points) each chunk's batch is
    ``(values, extra chunk)``. The chunks are handed out to the devices in the order
    given; the result is in the order of the points. ``on_batch(k)``: chunk
    ``bounds[k]`` is done."""
    batches = []
    for s, e in bounds:
        values = chunk_values(points, s, e, chunk_size, dtype)
        if extra is not None:
            values = (values, {k: pad(v[s:e], chunk_size) for k, v in extra.items()})
        batches.append(values)
    outs = runner.map(batches, context, on_batch=on_batch)
    by_start = sorted(zip(bounds, outs, strict=True), key=lambda x: x[0][0])
    return concat([{k: v[: e - s] for k, v in o.items()} for (s, e), o in by_start])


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


@dataclasses.dataclass(frozen=True)
class Sweep:
    """A sweep's compiled functions bound to devices, and how to run a group of chunks.

    - ``fn``: a batch function ``(values, *context) -> outputs`` or a
      :class:`TwoPassBatch`; ``context``: ``(template, protocol, numerics)``.
    - ``chunk_size``, ``dtype``; ``devices`` (default
      :func:`~stickslip_jax.sweep.default_devices`).
    """

    fn: Callable | TwoPassBatch
    context: tuple
    chunk_size: int
    dtype: np.dtype
    devices: Sequence[jax.Device] | None = None

    @property
    def runners(self):
        fns = (self.fn.first, self.fn.second) if isinstance(self.fn, TwoPassBatch) else (self.fn,)
        return tuple(batch_runner(f, self.devices) for f in fns)

    @property
    def group_chunks(self) -> int:
        """Chunks per group: ``SORT_GROUP_CHUNKS`` per device."""
        return SORT_GROUP_CHUNKS * self.runners[0].n_devices

    def queue_points(self, group_points: int) -> int:
        """Points ``P`` of each device's queue for a group of ``group_points``.

        On CPU devices ``chunk_size`` (the lanes) times ``SORT_GROUP_CHUNKS`` (a group's
        chunks per device), or more if a group needs it: ``P`` follows the lanes alone,
        so every sweep with the same lanes shares the compiled queue whatever its size
        (its padding's solves are not run, nor an indicator's own solves for a chunk
        of padding only, see ``_passes._chunk_map``). On accelerators, whose default
        chunk is as large as the memory budget allows, the chunks a group needs
        rounded up to a power of two (at most ``SORT_GROUP_CHUNKS``), so that the
        queue stays within that budget's order of memory.
        """
        runner = self.runners[0]
        need = math.ceil(math.ceil(group_points / runner.n_devices) / self.chunk_size)
        if all(d.platform == "cpu" for d in runner.devices):
            return self.chunk_size * max(need, SORT_GROUP_CHUNKS)
        return self.chunk_size * min(_power_of_two_at_least(need), max(need, SORT_GROUP_CHUNKS))


def compute_group(sweep: Sweep, points, bounds, report=None, stats=None) -> list[dict]:
    """The outputs of the chunks ``bounds`` (a list of ``(start, stop)``), one dict each.

    A single-pass ``fn`` computes each chunk; a :class:`TwoPassBatch` runs its first
    pass over the chunks, sorts all their points by ``order_by`` (a stable sort) and
    runs the second pass over the sorted points in chunks of ``chunk_size``, the most
    expensive chunk first (so that on several devices the last chunks to start are
    the cheap ones). A queued one runs each pass as one queue per device
    (:func:`_queued_group`). ``report(n)``: ``n`` more points' worth of work is done
    (the calls of a group add up to its points; see ``FIRST_PASS_SHARE``); ``stats``:
    a list that gets the lane statistics of each queue (``lane_steps``,
    ``used_steps``, ``pass``).
    """
    fn, chunk_size = sweep.fn, sweep.chunk_size
    index = np.concatenate([np.arange(s, e) for s, e in bounds])
    sub = {k: np.asarray(v)[index] for k, v in points.items()}
    n = len(index)
    local = list(iter_chunks(n, chunk_size))
    progress = _GroupProgress(report, n)

    def run(runner, pts, chunks, share, last_pass, extra=None):
        on_batch = progress(chunks, share, last_pass=last_pass)
        return _map_chunks(
            runner, pts, chunks, chunk_size, sweep.context, sweep.dtype, extra, on_batch
        )

    if not isinstance(fn, TwoPassBatch):
        (runner,) = sweep.runners
        out = run(runner, sub, local, 1.0, last_pass=True)
    elif fn.queued:
        out = _queued_group(sweep, sub, progress, stats)
    else:
        first_runner, second_runner = sweep.runners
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


def _queued_group(sweep: Sweep, sub: dict, progress: _GroupProgress, stats) -> dict:
    """Both passes of a queued :class:`TwoPassBatch` over the points ``sub``.

    Each pass is one program over all the devices (:func:`sharded_call`) that deals the
    points to them in turn (device ``d`` of ``D`` takes points ``d, d + D, ...``), one
    queue per device: the first pass in the given order, the second sorted by
    ``order_by``, the most expensive first, so that a queue ends with its cheapest
    solves (a lane that finishes last then waits least).
    """
    fn = sweep.fn
    first_call, second_call = (sharded_call(f, sweep.devices) for f in (fn.first, fn.second))
    n_devices = first_call.n_devices
    n = len(next(iter(sub.values())))
    size = sweep.queue_points(n)

    def stack(arrays, queues, dtype=None):
        # A device without points gets a copy of the first one (``n_valid`` 0).
        rows = [pad(np.asarray(arrays)[q if len(q) else [0]], size) for q in queues]
        return np.stack(rows) if dtype is None else np.stack(rows).astype(dtype)

    def run(call, order, share, last_pass, extra, name):
        queues = [order[d::n_devices] for d in range(n_devices)]
        values = {k: stack(v, queues, sweep.dtype) for k, v in sub.items()}
        more = None if extra is None else {k: stack(v, queues) for k, v in extra.items()}
        n_valid = np.asarray([len(q) for q in queues], np.int32)
        batch = QueueBatch(values, more, n_valid, sweep.chunk_size, _passes.SEGMENT_STEPS)
        placed = call.place(batch)
        ahead = None
        if extra is None:
            ahead = _compile_second_ahead(placed, first_call, second_call, sweep.context)
        out, st = call(placed, sweep.context)
        if ahead is not None:
            ahead.join()
        on_batch = progress([(0, len(q)) for q in queues], share, last_pass=last_pass)
        result = {k: np.empty((n, *v.shape[2:]), v.dtype) for k, v in out.items()}
        for d, q in enumerate(queues):
            for k, v in out.items():
                result[k][q] = v[d, : len(q)]
            if stats is not None and len(q):
                stats.append({"pass": name, **{k: int(v[d]) for k, v in st.items()}})
            if on_batch is not None:
                on_batch(d)
        return result

    first = run(first_call, np.arange(n), FIRST_PASS_SHARE, False, None, "first")
    order = np.argsort(first[fn.order_by], kind="stable")[::-1]
    return run(second_call, order, 1.0 - FIRST_PASS_SHARE, True, first, "second")


def _compile_second_ahead(placed: QueueBatch, first_call, second_call, context):
    """Start compiling the second pass's program while the first pass compiles and
    runs (:meth:`~._devices._ShardedCall.compile_ahead`): the second pass's inputs are
    shaped like the first's, with the first's outputs as ``extra`` (zeros here). XLA
    compiles a program partly on one core (its HLO passes, each step loop's kernel),
    so the two compilations fill each other's idle core: the paper's section's first
    call with no compilation cache took 10.2 s instead of 11.3 s, its compilation 0.87x
    (benchmarks/RESULTS.md, section AE). The thread, or ``None`` when the programs
    cannot be lowered here."""
    shapes = first_call.out_shapes(placed, context)
    if shapes is None:
        return None
    outputs, _ = shapes
    zeros = {k: np.zeros(v.shape, v.dtype) for k, v in outputs.items()}
    twin = QueueBatch(
        placed.values, first_call.place(zeros), placed.n_valid, placed.lanes, placed.steps
    )
    return second_call.compile_ahead(twin, context)


def run_chunks(
    sweep: Sweep,
    points: dict[str, np.ndarray],
    *,
    on_chunk: Callable[[int, int], None] | None = None,
) -> dict[str, np.ndarray]:
    """Run ``sweep`` over all ``points`` chunk by chunk, in groups of
    ``sweep.group_chunks``; the outputs concatenated as NumPy arrays.

    ``on_chunk(n, total)`` is called as work finishes, ``n`` points' worth at a time
    (per chunk of each pass, see ``FIRST_PASS_SHARE``; the calls add up to the points);
    a :class:`~stickslip_jax.sweep.Progress` also gets ``finish``.
    """
    n_points = len(next(iter(points.values())))

    def report(m):
        if on_chunk is not None:
            on_chunk(m, n_points)

    outputs = Outputs(n_points)
    for group in groups(list(iter_chunks(n_points, sweep.chunk_size)), sweep.group_chunks):
        for (start, _), piece in zip(
            group, compute_group(sweep, points, group, report), strict=True
        ):
            outputs.put(start, piece, "chunk")
    if isinstance(on_chunk, Progress) and "status" in (outputs.arrays or {}):
        on_chunk.finish(f"{n_points} points: {format_counts(outputs.counts)}")
    assert outputs.arrays is not None
    return outputs.arrays
