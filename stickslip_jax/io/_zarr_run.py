"""Running a sweep through a Zarr store, locally or as tasks on a Dask cluster.

:func:`run_with_zarr` computes the blocks of a :class:`~stickslip_jax.io.ZarrStore`
that are not done, in groups (as :func:`~stickslip_jax.io.run_with_store` does), and
returns the flat outputs read back from the store. With ``client`` (a
``dask.distributed.Client``) the blocks are tasks on the cluster's workers: each task
opens the store, computes its blocks that are still missing and writes them into their
regions; a task lost with its worker is run again by the scheduler, and a block a lost
task had already stored is not computed again. With ``process_count > 1`` (no Dask;
e.g. a SLURM job array) process ``i`` computes the blocks ``b`` with
``b % process_count == i`` and waits for the others.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
import secrets
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor

import equinox as eqx
import jax
import numpy as np

from .._setup import compute_settings
from ..sweep import (
    Grid,
    Progress,
    QueueBatch,
    Sweep,
    TwoPassBatch,
    compute_group,
    default_devices,
    format_counts,
    groups,
    status_counts as _status_counts,
)
from . import _files
from ._layout import points_of
from ._store import StoreError, StoreIncompleteError
from ._zarr import ZarrStore, is_new_store

__all__ = ["check_compute_settings", "output_shapes", "run_with_zarr", "workers_compute_settings"]

logger = logging.getLogger("stickslip_jax")


def output_shapes(sweep: Sweep, names) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """``name -> (trailing shape, dtype)`` of the sweep's outputs per point, from the
    shapes of its batch functions (``eqx.filter_eval_shape``: nothing is computed)."""
    values = {k: jax.ShapeDtypeStruct((sweep.chunk_size,), sweep.dtype) for k in names}
    fn = sweep.fn
    if isinstance(fn, TwoPassBatch) and fn.queued:
        n = jax.ShapeDtypeStruct((), np.int32)
        batch = QueueBatch(values, None, n, sweep.chunk_size)
        first, _ = eqx.filter_eval_shape(fn.first, batch, *sweep.context)
        batch = QueueBatch(values, first, n, sweep.chunk_size)
        out, _ = eqx.filter_eval_shape(fn.second, batch, *sweep.context)
    elif isinstance(fn, TwoPassBatch):
        first = eqx.filter_eval_shape(fn.first, values, *sweep.context)
        out = eqx.filter_eval_shape(fn.second, (values, first), *sweep.context)
    else:
        out = eqx.filter_eval_shape(fn, values, *sweep.context)
    return {k: (tuple(v.shape[1:]), np.dtype(v.dtype)) for k, v in out.items()}


def _write_blocks(store: ZarrStore, blocks, pieces, sleep: float = 0.0) -> None:
    for i, piece in zip(blocks, pieces, strict=True):
        store.write(i, piece)
        if sleep > 0:
            time.sleep(sleep)


def _compute_blocks(store: ZarrStore, sweep: Sweep, points, blocks, report=None) -> list[dict]:
    """The outputs of ``blocks`` of ``store`` (``points``: the blocks' points,
    concatenated in block order), one dict per block."""
    sizes = [len(store.points(i)) for i in blocks]
    ends = np.cumsum(sizes)
    bounds = [(int(e - s), int(e)) for s, e in zip(sizes, ends, strict=True)]
    return compute_group(sweep, points, bounds, report)


def _sub_points(store: ZarrStore, points: Mapping[str, np.ndarray], blocks) -> dict:
    index = np.concatenate([store.points(i) for i in blocks])
    return {k: np.asarray(v)[index] for k, v in points.items()}


def _here_compute_settings() -> dict:
    return _files.json_normal(compute_settings(default_devices()))


def workers_compute_settings(client) -> dict:
    """:func:`~stickslip_jax._setup.compute_settings` of the workers of ``client`` (a
    ``dask.distributed.Client``); this process's own while the cluster has no workers
    (each task checks its worker, :func:`check_compute_settings`). A ``ValueError``
    when the workers differ: one store holds results computed one way."""
    found = client.run(_here_compute_settings)
    kinds = {_files.fingerprint(v): v for v in found.values()}
    if len(kinds) > 1:
        raise ValueError(
            f"the cluster's workers compute with different settings ({found}): one store "
            "holds results computed one way; give them the same backend and XLA settings "
            "(STICKSLIP_JAX_LOOP_KERNELS, STICKSLIP_JAX_VECTOR_WIDTH)."
        )
    return next(iter(kinds.values())) if kinds else _here_compute_settings()


def check_compute_settings(config: Mapping, path) -> None:
    """A :class:`StoreError` unless this process computes as the store's ``config``
    records (its ``compute`` section; none recorded: nothing to check)."""
    recorded = config.get("compute")
    here = _here_compute_settings()
    if recorded is not None and recorded != here:
        raise StoreError(
            f"store {str(path)!r} holds results computed with {recorded}, but this worker "
            f"computes with {here}; give the workers the store's settings."
        )


#: The sweeps unpickled in this (worker) process, by the SHA-256 of their pickle: the
#: tasks of one sweep share one Sweep, so its functions are compiled once per worker.
_SWEEPS: dict[str, Sweep] = {}


def _task(path: str, config: dict, blob: bytes, x64: bool, blocks, points, sleep: float):
    """One Dask task: the blocks of ``blocks`` not yet done, computed and stored
    (``points``: one dict of parameter values per block)."""
    import cloudpickle

    with jax.enable_x64(x64):
        key = hashlib.sha256(blob).hexdigest()
        if key not in _SWEEPS:
            _SWEEPS.clear()
            _SWEEPS[key] = cloudpickle.loads(blob)
        sweep = _SWEEPS[key]
        check_compute_settings(config, path)
        store = ZarrStore(path, config, writable=True)
        todo = [k for k, i in enumerate(blocks) if not store.has(i)]
        if not todo:
            return 0
        sub = {n: np.concatenate([points[k][n] for k in todo]) for n in points[0]}
        todo = [blocks[k] for k in todo]
        _write_blocks(store, todo, _compute_blocks(store, sweep, sub, todo), sleep)
        return len(todo)


def _run_on_cluster(client, store: ZarrStore, sweep: Sweep, points, todo, bar, sleep) -> int:
    """Submit ``todo`` as tasks to ``client``; the number of blocks computed."""
    import cloudpickle
    from distributed import as_completed

    n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    per_task = max(1, min(sweep.group_chunks, math.ceil(len(todo) / (2 * n_workers))))
    blob = cloudpickle.dumps(sweep)
    x64 = np.dtype(sweep.dtype) == np.float64
    tasks = list(groups(todo, per_task))
    # Keys unique to this call: Dask gives a submission whose key is still held the
    # existing task's result, so a second sweep of the same configuration into another
    # store on the same client (concurrently, or while the first one's tasks are still
    # held) would get the first one's results and leave its own store empty.
    call = secrets.token_hex(4)
    futures = {
        client.submit(
            _task,
            os.path.abspath(store.path),  # a worker's working directory may differ
            store.config,
            blob,
            x64,
            blocks,
            [_sub_points(store, points, [i]) for i in blocks],
            sleep,
            key=f"stickslip_jax-block-{store.fingerprint[:12]}-{call}-{blocks[0]}",
            pure=False,
        ): blocks
        for blocks in tasks
    }
    computed = 0
    for future in as_completed(futures):
        computed += future.result()
        if bar is not None:
            bar(sum(len(store.points(i)) for i in futures[future]))
    return computed


def run_with_zarr(
    sweep: Sweep,
    grid: Grid,
    config: Mapping,
    store,
    *,
    on_chunk=None,
    process_index: int = 0,
    process_count: int = 1,
    wait: float | None = None,
    client=None,
) -> dict[str, np.ndarray]:
    """Run ``sweep`` over ``grid`` through the Zarr store ``store``; the flat outputs.

    As :func:`~stickslip_jax.io.run_with_store` (``config``, ``on_chunk``, the process
    split, ``wait``); ``client``: a ``dask.distributed.Client`` whose workers compute
    the blocks (then the process split must be left at its default).
    """
    from ._resume import TEST_SLEEP_ENV

    names = list(grid.points)
    outputs = None
    if is_new_store(store):
        outputs = output_shapes(sweep, names)
    st = ZarrStore(store, config, outputs=outputs, along=points_of(grid))
    sleep = float(os.environ.get(TEST_SLEEP_ENV, "0") or 0)
    present = st.present()
    mine = [i for i in range(st.n_chunks) if i % process_count == process_index]
    todo = [i for i in mine if i not in present]
    count = process_count
    where = f"store {str(st.path)!r}" + (
        f", process {process_index} of {count}" if count > 1 else ""
    )
    logger.info(
        "%s: %d of %d blocks already stored, %d to compute%s",
        where,
        len(present),
        st.n_chunks,
        len(todo),
        " on the cluster" if client is not None else " here",
    )
    bar = on_chunk if isinstance(on_chunk, Progress) else None
    if bar is not None:
        mine_points = sum(len(st.points(i)) for i in mine)
        left = sum(len(st.points(i)) for i in todo)
        if count > 1:
            bar.label = f"{bar.label} process {process_index}/{count}"
        bar.start(mine_points, initial=mine_points - left)
    computed = 0
    if todo:
        st.prepare_writes()
    if client is not None and todo:
        computed = _run_on_cluster(client, st, sweep, grid.points, todo, bar, sleep)
    else:

        def report(m):
            if on_chunk is not None:
                on_chunk(m, st.n_points)

        # A group is written by a writer thread while the next one is computed (at
        # most one group waits for its writes: a kill loses at most two groups).
        with ThreadPoolExecutor(1, thread_name_prefix="stickslip_jax-zarr") as writer:
            pending = None
            for group in groups(todo, sweep.group_chunks):
                fresh = [i for i in group if count == 1 or not st.has(i)]
                for i in set(group) - set(fresh):
                    report(len(st.points(i)))
                if not fresh:
                    continue
                pieces = _compute_blocks(
                    st, sweep, _sub_points(st, grid.points, fresh), fresh, report
                )
                if pending is not None:
                    pending.result()  # a failed write raises here
                pending = writer.submit(_write_blocks, st, fresh, pieces, sleep)
                computed += len(fresh)
            if pending is not None:
                pending.result()

    deadline = None if wait is None else time.monotonic() + float(wait)
    while True:
        missing = sorted(set(range(st.n_chunks)) - st.present())
        if not missing:
            break
        if count == 1:
            raise StoreIncompleteError(f"{where}: blocks {missing[:20]} are still missing.")
        if deadline is not None and time.monotonic() >= deadline:
            shown = ", ".join(map(str, missing[:20])) + (", ..." if len(missing) > 20 else "")
            raise StoreIncompleteError(
                f"{where}: this process's {len(mine)} blocks are stored ({computed} computed "
                f"in this call), but {len(missing)} block(s) of other processes are still "
                f"missing after waiting {wait} s ({shown}). Call again later, or call "
                f"{st.config.get('function', 'classify_grid')} with process_count=1 once "
                "they are done; process_count=1 also computes blocks whose owners died."
            )
        time.sleep(1.0)
    result = st.load()
    counts = _status_counts(result["status"]) if "status" in result else {}
    summary = (
        f"{st.n_points} points: {format_counts(counts)}; {computed} chunk(s) computed "
        f"in this call, {st.n_chunks - computed} read from the store"
    )
    logger.info("%s: %s", where, summary)
    if bar is not None:
        bar.finish(summary)
    return result
