"""A store's ``grid`` section: the swept axes, or the points given one by one, as JSON
data, and back as the arrays the stores lay their Datasets out with.

A grid (:func:`~stickslip_jax.sweep.make_grid`) records its axes (``axes``,
``axis_order``) and fixed values (``scalars``); points (``classify_points``,
:func:`~stickslip_jax.sweep.make_points`) record the one axis ``point`` (``0 .. N-1``)
and, in ``points``, the varied parameters' names, the number of points and a SHA-256
digest of their values, so that a store is resumed only by the call that wrote it (the
same points in the same order) while its configuration stays small whatever the
sample's size (it is read by every process and Dask task that opens the store). The
values themselves are the coordinates of a Zarr store and, in a netCDF folder, the
file :data:`POINTS_FILE` beside its manifest; both are checked against the digest
when read. A grid's section has no ``points`` entry (the stores of grids written before
points had one keep their configuration).
"""

from __future__ import annotations

import hashlib
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..sweep import Grid
from . import _files

__all__ = [
    "POINTS_FILE",
    "checked_points",
    "config_axes",
    "grid_config",
    "per_point_names",
    "points_digest",
    "points_of",
    "read_points",
    "write_points",
]

#: A netCDF-folder store's points (``classify_points``): their varied parameters'
#: values, one array each, beside the manifest.
POINTS_FILE = "points.npz"


def points_of(grid: Grid) -> dict[str, np.ndarray] | None:
    """The varied parameters of points given one by one (float64, in point order);
    ``None`` for a grid."""
    if grid.varied is None:
        return None
    return {name: np.asarray(grid.points[name], np.float64) for name in grid.varied}


def points_digest(values: Mapping[str, np.ndarray]) -> str:
    """SHA-256 of the names and float64 values of a point set (in its order)."""
    digest = hashlib.sha256()
    for name, value in values.items():
        digest.update(name.encode())
        digest.update(np.ascontiguousarray(value, np.float64).tobytes())
    return digest.hexdigest()


def grid_config(grid: Grid) -> dict:
    """The ``grid`` section of a store's configuration (JSON-normal lists)."""
    config = {
        "axes": {k: np.asarray(v, np.float64).tolist() for k, v in grid.axes.items()},
        "axis_order": list(grid.axes),
        "scalars": {k: float(v) for k, v in grid.scalars.items()},
    }
    values = points_of(grid)
    if values is not None:
        config["points"] = {
            "names": list(values),
            "n": int(grid.size),
            "sha256": points_digest(values),
        }
    return config


def config_axes(config: Mapping) -> dict[str, np.ndarray]:
    """The dimension coordinates of a ``grid`` section: float64 parameter values, or
    the int64 point numbers of points given one by one (as the Dataset has them)."""
    dtype = np.int64 if "points" in config else np.float64
    return {k: np.asarray(config["axes"][k], dtype) for k in config["axis_order"]}


def per_point_names(config: Mapping) -> list[str]:
    """The parameters a chunk file records at each of its points (checked when it is
    read): a grid's axes, or the varied parameters of points given one by one."""
    if "points" in config:
        return list(config["points"]["names"])
    return list(config["axis_order"])


def checked_points(values: Mapping[str, np.ndarray], config: Mapping) -> bool:
    """Whether ``values`` are the points a ``grid`` section's digest names."""
    want = config["points"]
    return list(values) == list(want["names"]) and points_digest(values) == want["sha256"]


def write_points(path: Path, values: Mapping[str, np.ndarray]) -> None:
    """:data:`POINTS_FILE` in the folder ``path`` (atomically; kept if present)."""
    final = Path(path) / POINTS_FILE
    if final.exists():  # (a complete store may be read-only)
        return

    def save(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            np.savez(f, **values)

    _files.atomic_write(final, save, exclusive=True)


def read_points(path: Path) -> dict[str, np.ndarray]:
    """The values in :data:`POINTS_FILE` of the folder ``path`` (an exception when it
    is missing or unreadable)."""
    with np.load(Path(path) / POINTS_FILE, allow_pickle=False) as data:
        return {name: np.asarray(data[name], np.float64) for name in data.files}
