"""What a store holds (:func:`store_status`), its Dataset (:func:`combine_store`) and
its chunk size (:func:`resume_chunk_size`), for both kinds of store: the netCDF folder
and the Zarr store (a path ending in ``.zarr``)."""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

from ..numerics import STATUS_MEANINGS
from ..sweep import Outputs, Progress, format_counts
from ._dataset import build_dataset, variable_from_json
from ._layout import POINTS_FILE, checked_points, config_axes, read_points
from ._store import MANIFEST, ChunkStore, StoreDamageError, StoreError, StoreIncompleteError
from ._zarr import ZarrStore, is_zarr_path
from ._zarr_chunks import missing_files

__all__ = ["StoreStatus", "combine_store", "resume_chunk_size", "store_status"]

logger = logging.getLogger("stickslip_jax")


@dataclass(frozen=True)
class StoreStatus:
    """What a store holds.

    - ``path``: the store directory.
    - ``config``: the configuration of the sweep (from the manifest).
    - ``n_points``, ``chunk_size``, ``n_chunks``: its layout.
    - ``done``, ``missing``: chunk indices present / still to compute (the damaged
      ones among them).
    - ``points_done``: points in the done chunks.
    - ``status_counts``: points per status over the done chunks.
    - ``damaged``: chunk indices whose files are there but unusable (truncated or
      changed outside stickslip_jax); never used. ``delete_to_repair``: the files to
      delete so that the same ``classify_grid`` call recomputes them (the chunk files
      of a netCDF folder, the blocks' ``done`` markers of a Zarr store).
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
    damaged: tuple[int, ...] = ()
    delete_to_repair: tuple[Path, ...] = ()

    @property
    def complete(self) -> bool:
        return not self.missing


def store_status(path: str | os.PathLike) -> StoreStatus:
    """Inspect the store at ``path`` without computing or changing anything.

    Raises a :class:`StoreError` when there is no store at ``path`` (or its
    configuration is unreadable); damaged chunks are reported in ``damaged``. A netCDF
    folder's chunk files are read whole; for a Zarr store, ``done``/``missing`` are its
    blocks (the Zarr chunks), the chunk files of every variable of the done blocks are
    checked to be there and their ``status`` chunks are read (with their checksums; the
    other variables' checksums are checked where ``classify_grid`` and
    :func:`combine_store` read them).
    """
    if is_zarr_path(path):
        return _zarr_status(path)
    content = ChunkStore.read_manifest(Path(path))
    store = ChunkStore(path, content["config"], writable=False)
    counts = dict.fromkeys(STATUS_MEANINGS, 0)
    done, damaged = [], {}
    for i in sorted(store.present()):
        try:
            outputs, _ = store.load(i)
        except StoreDamageError as e:
            damaged[i] = e.delete_to_repair[0]
            continue
        except FileNotFoundError:  # deleted meanwhile
            continue
        done.append(i)
        if "status" in outputs:
            _count(counts, outputs["status"])
    bounds = [store.bounds(i) for i in done]
    return _status(store, store.chunk_size, done, damaged, bounds, counts)


def _count(counts: dict[str, int], codes) -> None:
    for code, c in enumerate(np.bincount(np.ravel(codes), minlength=len(counts))):
        counts[STATUS_MEANINGS[code]] += int(c)


def _status(store, chunk_size, done, damaged, bounds, counts) -> StoreStatus:
    return StoreStatus(
        path=store.path,
        config=store.config,
        n_points=store.n_points,
        chunk_size=int(chunk_size),
        n_chunks=store.n_chunks,
        done=tuple(done),
        missing=tuple(sorted(set(range(store.n_chunks)) - set(done))),
        points_done=sum(stop - start for start, stop in bounds),
        status_counts=counts,
        damaged=tuple(sorted(damaged)),
        delete_to_repair=tuple(damaged[i] for i in sorted(damaged)),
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
            f"the same {config.get('function', 'classify_grid')} call and store=path."
        )
    if zarr_store:
        if "points" in config["grid"]:
            store.along = _zarr_points(store)
        return store.dataset(store.load())
    bar = Progress(store.n_points, enabled=progress, label="combine_store")
    outputs = Outputs(store.n_points, StoreError)

    def put(i, piece):
        start, stop = store.bounds(i)
        outputs.put(start, piece, f"chunk file {str(store.chunk_path(i))!r}")
        bar.update(stop - start)

    store.load_each(range(store.n_chunks), put)  # every damaged file named
    bar.finish(f"{store.n_points} points: {format_counts(outputs.counts)}")
    grid, ds = config["grid"], config["dataset"]
    along = None
    if "points" in grid:  # points given one by one: their values beside the manifest
        try:
            along = read_points(path)
        except Exception:  # missing, truncated, not an npz file
            along = None
        if along is None or not checked_points(along, grid):
            file = Path(path) / POINTS_FILE
            raise StoreDamageError(
                f"the points file {str(file)!r} of store {str(path)!r} is missing or not "
                "the store's points; delete it and call the same classify_points call "
                "with store=path to write it again.",
                [file],
            )
    return build_dataset(
        config_axes(grid),
        grid["scalars"],
        {k: tuple(v) for k, v in ds["parameters"].items()},
        outputs.arrays,
        [variable_from_json(v) for v in ds["variables"]],
        ds["attrs"],
        n=int(config["system"]["n"]),
        title=ds["title"],
        along=along,
    )


def _zarr_points(store: ZarrStore) -> dict[str, np.ndarray]:
    """The coordinates of a Zarr store's points given one by one, read back and checked
    against the digest in its configuration."""
    root = store.zarr.open_group(store.path, mode="r", zarr_format=2, use_consolidated=True)
    names = store.config["grid"]["points"]["names"]
    values = {n: np.asarray(root[n][:], np.float64) for n in names if n in root}
    if not checked_points(values, store.config["grid"]):
        raise StoreDamageError(
            f"the point coordinates of Zarr store {str(store.path)!r} are not its points "
            "(changed outside stickslip_jax); delete the store to compute it again.",
            [store.path],
        )
    return values


def _zarr_status(path) -> StoreStatus:
    store = ZarrStore(path, ZarrStore.read_config(path), writable=False)
    counts = dict.fromkeys(STATUS_MEANINGS, 0)
    present = store.present()
    bad = missing_files(store, present)
    status = store.arrays(("status",)).get("status")
    done = []
    for i in sorted(present - set(bad)):  # reads the done blocks only: the cost grows with them
        if status is not None:
            try:  # with its checksum
                codes = np.asarray(status[store.slices(i)])
            except Exception as e:  # numcodecs / zarr raise many kinds
                bad[i] = f"status: {type(e).__name__}: {e}"
                continue
            if codes.min(initial=0) < 0 or codes.max(initial=0) >= len(counts):
                bad[i] = "status values out of range"
                continue
            _count(counts, codes)
        done.append(i)
    bounds = [(0, len(store.points(i))) for i in done]
    damaged = {i: store.done_file(i) for i in bad}
    return _status(store, store.config["layout"]["chunk_size"], done, damaged, bounds, counts)


def resume_chunk_size(store, default: int) -> int:
    """The chunk size of the store at ``store``, for a call that did not choose one:
    the store's (its results do not depend on it, and it is part of the store's
    configuration), else ``default`` (no store there yet, or one that opening refuses
    anyway, with the reason)."""
    size = None
    try:
        path = Path(store)
        if is_zarr_path(store) and path.is_dir():
            size = ZarrStore.read_config(path)["layout"]["chunk_size"]
        elif not is_zarr_path(store) and (path / MANIFEST).is_file():
            size = ChunkStore.read_manifest(path)["config"]["layout"]["chunk_size"]
    except (StoreError, ImportError, OSError, KeyError, TypeError):
        return default
    if not (isinstance(size, int) and not isinstance(size, bool) and size > 0):
        return default
    if size != default:
        logger.info(
            "store %r: resuming with its chunk_size=%d (the default here would be %d)",
            str(path),
            size,
            default,
        )
    return size
