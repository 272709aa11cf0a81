"""A store's ``grid`` section: the swept axes, or the points given one by one, as JSON
data, and back as the arrays the stores lay their Datasets out with.

A grid (:func:`~stickslip_jax.sweep.make_grid`) records its axes (``axes``,
``axis_order``) and fixed values (``scalars``); points (``classify_points``,
:func:`~stickslip_jax.sweep.make_points`) record the one axis ``point`` (``0 .. N-1``)
and, in ``points``, the values of every varied parameter at every point, so that a
store is resumed only by the call that wrote it (the same points in the same order).
A grid's section has no ``points`` entry (the stores of grids written before points
had one keep their configuration).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..sweep import Grid

__all__ = ["config_along", "config_axes", "grid_config", "per_point_names"]


def grid_config(grid: Grid) -> dict:
    """The ``grid`` section of a store's configuration (JSON-normal lists)."""
    config = {
        "axes": {k: np.asarray(v, np.float64).tolist() for k, v in grid.axes.items()},
        "axis_order": list(grid.axes),
        "scalars": {k: float(v) for k, v in grid.scalars.items()},
    }
    if grid.varied is not None:
        config["points"] = {
            name: np.asarray(grid.points[name], np.float64).tolist() for name in grid.varied
        }
    return config


def config_axes(config: Mapping) -> dict[str, np.ndarray]:
    """The dimension coordinates of a ``grid`` section: float64 parameter values, or
    the int64 point numbers of points given one by one (as the Dataset has them)."""
    dtype = np.int64 if "points" in config else np.float64
    return {k: np.asarray(config["axes"][k], dtype) for k in config["axis_order"]}


def config_along(config: Mapping, where: slice = slice(None)) -> dict[str, np.ndarray] | None:
    """The varied parameters of points given one by one, at the points ``where``
    (coordinates along ``point``); ``None`` for a grid."""
    if "points" not in config:
        return None
    return {k: np.asarray(v, np.float64)[where] for k, v in config["points"].items()}


def per_point_names(config: Mapping) -> list[str]:
    """The parameters a chunk file records at each of its points (checked when it is
    read): a grid's axes, or the varied parameters of points given one by one."""
    if "points" in config:
        return list(config["points"])
    return list(config["axis_order"])
