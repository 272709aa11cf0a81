"""Running a sweep through a store, and reading a store back.

:func:`run_with_store` streams each finished group of chunks to a
:class:`~stickslip_jax.io.ChunkStore` and resumes from it; several processes (hosts,
batch jobs) share one store by chunk ownership (chunk ``i`` belongs to process
``i % process_count``; each computes its own chunks, then waits for the others'; a call
with ``process_count=1`` computes whatever is still missing, so it both combines the
pieces and repairs a store whose other processes died). :func:`store_status` tells
what a store holds; :func:`combine_store` assembles the Dataset of a complete store
from the store alone.

Test hook: the environment variable ``STICKSLIP_JAX_TEST_CHUNK_SLEEP`` (seconds, a
float) makes the loop sleep after every stored chunk, so that tests can kill a sweep
between two chunks. It is read only when a store is used and is meant for tests only.
"""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Mapping

import jax
import numpy as np

from .._setup import compute_settings
from ..numerics import is_real_number
from ..sweep import (
    Grid,
    Outputs,
    Progress,
    Sweep,
    compute_group,
    default_devices,
    format_counts,
    groups,
    status_counts,
)
from . import _files
from ._layout import grid_config, points_of, write_points
from ._store import ChunkStore, StoreError, StoreIncompleteError
from ._zarr import is_zarr_path
from ._zarr_run import run_with_zarr, workers_compute_settings

__all__ = ["TEST_SLEEP_ENV", "run_with_store", "store_config"]

logger = logging.getLogger("stickslip_jax")

#: Environment variable of the test hook (see the module docstring).
TEST_SLEEP_ENV = "STICKSLIP_JAX_TEST_CHUNK_SLEEP"

#: Seconds between two looks at the store while waiting for other processes.
POLL_INTERVAL: float = 1.0


def store_config(
    *,
    function: str,
    system: Mapping,
    grid: Grid,
    protocol: Mapping,
    numerics: Mapping,
    indicators: Mapping,
    chunk_size: int,
    dataset: Mapping,
) -> dict:
    """Everything the stored results depend on, as JSON-normal data.

    ``system``: the system's structure (class, ``n``, template and fixed data);
    ``protocol``, ``numerics``, ``indicators``: their configurations; ``dataset``: what
    :func:`combine_store` builds the Dataset from (title, parameter metadata,
    variables, attributes).
    """
    import diffrax

    from .. import __version__
    from ._store import FORMAT, FORMAT_VERSION

    n_points = grid.size
    config = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "function": function,
        "versions": {
            "stickslip_jax": __version__,
            "jax": jax.__version__,
            "diffrax": diffrax.__version__,
        },
        "system": dict(system),
        "grid": grid_config(grid),
        "protocol": dict(protocol),
        "numerics": dict(numerics),
        "indicators": dict(indicators),
        "layout": {
            "n_points": int(n_points),
            "chunk_size": int(chunk_size),
            "n_chunks": math.ceil(n_points / chunk_size),
        },
        "dataset": dict(dataset),
    }
    return _files.json_normal(config)


def _axis_points(grid: Grid, start: int, stop: int) -> dict[str, np.ndarray]:
    """The parameters a chunk file records at its points (``per_point_names``)."""
    names = grid.axes if grid.varied is None else grid.varied
    return {name: grid.points[name][start:stop] for name in names}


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


def run_with_store(
    sweep: Sweep,
    grid: Grid,
    config: Mapping,
    store,
    *,
    on_chunk=None,
    process_index: int | None = None,
    process_count: int | None = None,
    wait: float | None = None,
    client=None,
) -> dict[str, np.ndarray]:
    """Run ``sweep`` over ``grid`` through the store ``store`` (a directory): chunks
    already stored are read, the others computed in groups and written as each group
    finishes.

    ``config`` is the sweep's configuration (:func:`store_config`). With
    ``process_count > 1`` this process computes the chunks ``i`` with
    ``i % process_count == process_index`` (default ``jax.process_index()`` /
    ``jax.process_count()``) and then waits up to ``wait`` seconds (``None``: until they
    are there) for the others' chunks. ``on_chunk(n, total)``: progress, as
    :func:`~stickslip_jax.sweep.run_chunks`.

    A path ending in ``.zarr`` is a Zarr store (:func:`~stickslip_jax.io.run_with_zarr`;
    ``client``, a ``dask.distributed.Client``, runs its blocks on the cluster).
    """
    points = grid.points
    if not (isinstance(store, str | os.PathLike) and isinstance(os.fspath(store), str)):
        raise TypeError(
            f"`store` must be a path (a str or os.PathLike), got {type(store).__name__} {store!r}."
        )
    if not os.fspath(store):
        raise ValueError(
            f"`store` must name a directory, got {store!r} (an empty path would be the "
            "current directory); leave `store` out for a sweep without a store."
        )
    if wait is not None and not (is_real_number(wait) and wait >= 0):
        raise ValueError(f"`wait` must be a non-negative number of seconds or None, got {wait!r}.")
    index, count = _process_split(process_index, process_count)
    zarr = is_zarr_path(store)
    if zarr and client is not None and count > 1:
        raise ValueError(
            "`client` runs a sweep on a Dask cluster; leave `process_index` and "
            "`process_count` out (they split a sweep between processes without Dask)."
        )
    if not zarr and client is not None:
        raise ValueError(
            "`client` needs a Zarr store that every worker writes into: give "
            f"store='....zarr' (got {str(store)!r})."
        )
    # How this process (or, with ``client``, the cluster's workers) computes: a store
    # resumed under another backend or XLA setting would mix results rounded two ways.
    if client is None:
        compute = compute_settings(sweep.devices or default_devices())
    else:
        compute = workers_compute_settings(client)
    if compute:  # (nothing to record: none, as a store written before recorded)
        config = {**config, "compute": compute}
    if zarr:
        return run_with_zarr(
            sweep,
            grid,
            config,
            store,
            on_chunk=on_chunk,
            process_index=index,
            process_count=count,
            wait=wait,
            client=client,
        )
    st = ChunkStore(store, config)
    if (values := points_of(grid)) is not None:  # what combine_store lays them out by
        try:
            write_points(st.path, values)
        except OSError as e:
            raise st._write_failure("the points", e) from e
    n_points, n_chunks = st.n_points, st.n_chunks
    sleep = float(os.environ.get(TEST_SLEEP_ENV, "0") or 0)

    def report(m):
        if on_chunk is not None:
            on_chunk(m, n_points)

    outputs = Outputs(n_points, StoreError)
    loaded: set[int] = set()

    def put(i: int, piece) -> None:
        outputs.put(st.bounds(i)[0], piece, f"chunk file {str(st.chunk_path(i))!r}")
        loaded.add(i)

    def chunk_points(i: int):
        return _axis_points(grid, *st.bounds(i))

    def load(i: int) -> None:
        st.load_each([i], put, chunk_points)

    st.load_each(sorted(st.present()), put, chunk_points)  # every damaged file named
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
    for group in groups(todo, sweep.group_chunks):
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
        pieces = compute_group(sweep, points, bounds, report)
        for i, (start, stop), piece in zip(fresh, bounds, pieces, strict=True):
            counts = status_counts(piece["status"]) if "status" in piece else None
            st.write(
                i,
                piece,
                _axis_points(grid, start, stop),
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
                f"{config.get('function', 'classify_grid')} with process_count=1 (or "
                "combine_store(path)) once they are done; process_count=1 also computes "
                "chunks whose owners died."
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
