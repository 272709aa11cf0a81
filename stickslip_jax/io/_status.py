"""What a store holds (:func:`store_status`) and its Dataset (:func:`combine_store`),
for both kinds of store: the netCDF folder and the Zarr store (a path ending in
``.zarr``)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from ..numerics import STATUS_MEANINGS
from ..sweep import Outputs, Progress, format_counts
from ._dataset import build_dataset, variable_from_json
from ._store import ChunkStore, StoreError, StoreIncompleteError
from ._zarr import ZarrStore, is_zarr_path

__all__ = ["StoreStatus", "combine_store", "store_status"]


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

    Raises a :class:`StoreError` when it is not a store or a chunk file is damaged. For
    a Zarr store, ``done``/``missing`` are its blocks (the Zarr chunks).
    """
    if is_zarr_path(path):
        return _zarr_status(path)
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
        missing=tuple(sorted(set(range(store.n_chunks)) - set(done))),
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

    zarr_store = is_zarr_path(path)
    if zarr_store:
        config = ZarrStore.read_config(path)
    else:
        config = ChunkStore.read_manifest(Path(path))["config"]
    stored_version = config.get("versions", {}).get("stickslip_jax")
    if stored_version != __version__:
        raise StoreError(
            f"store {str(path)!r} was written by stickslip_jax {stored_version}, this is "
            f"{__version__}; it cannot be combined by this version."
        )
    store = (ZarrStore if zarr_store else ChunkStore)(path, config, writable=False)
    missing = sorted(set(range(store.n_chunks)) - store.present())
    if missing:
        shown = ", ".join(map(str, missing[:20])) + (", ..." if len(missing) > 20 else "")
        raise StoreIncompleteError(
            f"store {str(path)!r} is missing {len(missing)} of {store.n_chunks} chunks "
            f"({shown}). Let the processes that own them finish, or compute them with "
            "the same classify_grid call and store=path."
        )
    if zarr_store:
        return store.dataset(store.load())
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


def _zarr_status(path) -> StoreStatus:
    store = ZarrStore(path, ZarrStore.read_config(path), writable=False)
    done = sorted(store.present())
    counts = dict.fromkeys(STATUS_MEANINGS, 0)
    points_done = 0
    status = store.array("status")
    for i in done:  # reads the done blocks only: the cost grows with them
        region = store.slices(i)
        points_done += int(np.prod([s.stop - s.start for s in region]))
        if status is not None:
            codes = np.bincount(np.asarray(status[region]).ravel(), minlength=len(counts))
            for code, c in enumerate(codes[: len(counts)]):
                counts[STATUS_MEANINGS[code]] += int(c)
    return StoreStatus(
        path=store.path,
        config=store.config,
        n_points=store.n_points,
        chunk_size=int(store.config["layout"]["chunk_size"]),
        n_chunks=store.n_chunks,
        done=tuple(done),
        missing=tuple(sorted(set(range(store.n_chunks)) - set(done))),
        points_done=points_done,
        status_counts=counts,
    )
