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
from dataclasses import dataclass
from pathlib import Path

import jax
import numpy as np
import xarray as xr

from ..numerics import STATUS_MEANINGS
from ..sweep import (
    Grid,
    Outputs,
    Progress,
    Sweep,
    compute_group,
    format_counts,
    groups,
    status_counts,
)
from . import _files
from ._dataset import build_dataset, variable_from_json
from ._store import ChunkStore, StoreError, StoreIncompleteError

__all__ = [
    "StoreStatus",
    "combine_store",
    "run_with_store",
    "store_config",
    "store_status",
]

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
        "grid": {
            "axes": {k: np.asarray(v, np.float64).tolist() for k, v in grid.axes.items()},
            "axis_order": list(grid.axes),
            "scalars": {k: float(v) for k, v in grid.scalars.items()},
        },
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
    return {name: grid.points[name][start:stop] for name in grid.axes}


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
    """
    points = grid.points
    if wait is not None and not (isinstance(wait, int | float) and wait >= 0):
        raise ValueError(f"`wait` must be a non-negative number of seconds or None, got {wait!r}.")
    index, count = _process_split(process_index, process_count)
    st = ChunkStore(store, config)
    n_points, n_chunks = st.n_points, st.n_chunks
    sleep = float(os.environ.get(TEST_SLEEP_ENV, "0") or 0)

    def report(m):
        if on_chunk is not None:
            on_chunk(m, n_points)

    outputs = Outputs(n_points, StoreError)
    loaded: set[int] = set()

    def load(i: int) -> None:
        start, stop = st.bounds(i)
        piece, _ = st.load(i, _axis_points(grid, start, stop))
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


@dataclass(frozen=True)
class StoreStatus:
    """What a store holds.

    - ``path``: the store directory.
    - ``config``: the configuration of the sweep (from the manifest).
    - ``n_points``, ``chunk_size``, ``n_chunks``: its layout.
    - ``done``, ``missing``: chunk indices present / still to compute.
    - ``points_done``: points in the present chunks.
    - ``status_counts``: points per status over the present chunks.
    """

    path: Path
    config: dict
    n_points: int
    chunk_size: int
    n_chunks: int
    done: tuple[int, ...]
    missing: tuple[int, ...]
    points_done: int
    status_counts: dict[str, int]

    @property
    def complete(self) -> bool:
        return not self.missing


def store_status(path: str | os.PathLike) -> StoreStatus:
    """Inspect the store at ``path`` without computing or changing anything.

    Raises a :class:`StoreError` when it is not a store or a chunk file is damaged.
    """
    content = ChunkStore.read_manifest(Path(path))
    store = ChunkStore(path, content["config"], writable=False)
    done = sorted(store.present())
    counts = dict.fromkeys(STATUS_MEANINGS, 0)
    points_done = 0
    for i in done:
        outputs, _ = store.load(i)
        start, stop = store.bounds(i)
        points_done += stop - start
        if "status" in outputs:
            for code, c in enumerate(np.bincount(outputs["status"], minlength=len(counts))):
                counts[STATUS_MEANINGS[code]] += int(c)
    return StoreStatus(
        path=store.path,
        config=store.config,
        n_points=store.n_points,
        chunk_size=store.chunk_size,
        n_chunks=store.n_chunks,
        done=tuple(done),
        missing=tuple(i for i in range(store.n_chunks) if i not in set(done)),
        points_done=points_done,
        status_counts=counts,
    )


def combine_store(path: str | os.PathLike, *, progress: bool = False) -> xr.Dataset:
    """The Dataset of a complete store, from the store alone (nothing is computed).

    Identical to the Dataset of the sweep that wrote the store (except ``history``).
    Raises a :class:`StoreIncompleteError` naming the missing chunks when the sweep is
    not finished (the same ``classify_grid`` call with ``store=path`` computes them),
    and a :class:`StoreError` when the store was written by another stickslip_jax
    version.
    """
    from .. import __version__

    content = ChunkStore.read_manifest(Path(path))
    config = content["config"]
    stored_version = config.get("versions", {}).get("stickslip_jax")
    if stored_version != __version__:
        raise StoreError(
            f"store {str(path)!r} was written by stickslip_jax {stored_version}, this is "
            f"{__version__}; it cannot be combined by this version."
        )
    store = ChunkStore(path, config, writable=False)
    missing = sorted(set(range(store.n_chunks)) - store.present())
    if missing:
        shown = ", ".join(map(str, missing[:20])) + (", ..." if len(missing) > 20 else "")
        raise StoreIncompleteError(
            f"store {str(path)!r} is missing {len(missing)} of {store.n_chunks} chunks "
            f"({shown}). Let the processes that own them finish, or compute them with "
            "the same classify_grid call and store=path."
        )
    bar = Progress(store.n_points, enabled=progress, label="combine_store")
    outputs = Outputs(store.n_points, StoreError)
    for i in range(store.n_chunks):
        start, stop = store.bounds(i)
        piece, _ = store.load(i)
        outputs.put(start, piece, f"chunk file {str(store.chunk_path(i))!r}")
        bar.update(stop - start)
    bar.finish(f"{store.n_points} points: {format_counts(outputs.counts)}")
    grid, ds = config["grid"], config["dataset"]
    axes = {k: np.asarray(grid["axes"][k], np.float64) for k in grid["axis_order"]}
    return build_dataset(
        axes,
        grid["scalars"],
        {k: tuple(v) for k, v in ds["parameters"].items()},
        outputs.arrays,
        [variable_from_json(v) for v in ds["variables"]],
        ds["attrs"],
        n=int(config["system"]["n"]),
        title=ds["title"],
    )
