"""Reductions -> Dataset: the xarray/CF layout of the results.

Each swept parameter is a dimension coordinate named after it, per-oscillator
quantities have an ``oscillator`` dimension ``1 .. n`` (and a variable with a
``trailing`` axis, e.g. a buffer of maxima, one more dimension after it), fixed
parameters are scalar coordinates, categories are integers with CF ``flag_values`` /
``flag_meanings``, and the configuration is stored in netCDF-safe attributes (numbers,
strings and a JSON string; no bools, dicts or None).
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Mapping, Sequence

import numpy as np
import xarray as xr

from ..indicators import Variable
from ..sweep import Grid

__all__ = [
    "REFERENCE",
    "build_dataset",
    "global_attrs",
    "grid_metadata",
    "oscillator_coord",
    "parameter_coords",
    "variable_from_json",
    "variable_to_json",
]

REFERENCE = (
    "J. Awrejcewicz, L. Dzyubak and C. Grebogi, Estimation of chaotic and regular "
    "(stick-slip and slip-slip) oscillations exhibited by coupled oscillators with dry "
    "friction, Nonlinear Dynamics 42 (2005)"
)


def _json_safe(value):
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def variable_to_json(var: Variable) -> dict:
    """A :class:`~stickslip_jax.indicators.Variable` as JSON-safe data (``trailing``
    only when it has one, so that the stores of other variables keep their
    configuration)."""
    data = {
        "name": var.name,
        "attrs": {k: _json_safe(v) for k, v in var.attrs.items()},
        "per_oscillator": bool(var.per_oscillator),
        "kind": var.kind,
    }
    if var.trailing is not None:
        data["trailing"] = [var.trailing[0], int(var.trailing[1])]
    return data


def variable_from_json(data: Mapping) -> Variable:
    attrs = dict(data["attrs"])
    if "flag_values" in attrs:
        attrs["flag_values"] = np.asarray(attrs["flag_values"], np.int8)
    trailing = data.get("trailing")
    trailing = None if trailing is None else (str(trailing[0]), int(trailing[1]))
    return Variable(data["name"], attrs, bool(data["per_oscillator"]), data["kind"], trailing)


def global_attrs(title: str, config: Mapping[str, object]) -> dict:
    """CF global attributes plus the configuration, netCDF-safe."""
    from .. import __version__

    attrs: dict[str, object] = {
        "Conventions": "CF-1.13",
        "title": title,
        "source": f"stickslip_jax {__version__}",
        "history": f"{datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds')}: "
        f"created by stickslip_jax {__version__}",
        "references": REFERENCE,
        "stickslip_jax_version": __version__,
        "config_json": json.dumps(config, sort_keys=True),
    }
    for key, value in config.items():
        if isinstance(value, bool):
            attrs[key] = int(value)
        elif isinstance(value, int | float | str):
            attrs[key] = value
        elif isinstance(value, list | tuple) and all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in value
        ):
            attrs[key] = np.asarray(value, dtype=np.float64)
    return attrs


def oscillator_coord(n: int) -> xr.Variable:
    """The ``oscillator`` coordinate ``1 .. n``."""
    return xr.Variable(
        "oscillator",
        np.arange(1, n + 1, dtype=np.int32),
        {"long_name": "oscillator (mass) index", "units": "1"},
    )


def parameter_coords(
    axes: Mapping[str, np.ndarray],
    scalars: Mapping[str, float],
    metadata: Mapping[str, tuple[str, str]],
    n: int,
    *,
    along: Mapping[str, np.ndarray] | None = None,
) -> dict[str, xr.Variable]:
    """Dimension coordinates of the swept parameters, scalar coordinates of the fixed
    ones (``metadata``: name -> (long_name, units)) and ``oscillator``.

    Points given one by one (``along``: the varied parameters' values): the single axis
    is ``point`` (``0 .. N - 1``), and each varied parameter a coordinate along it."""
    coords: dict[str, xr.Variable] = {}
    if along is not None:
        (dim,) = axes
        coords[dim] = xr.Variable(dim, axes[dim], {"long_name": "point index", "units": "1"})
        for name, values in along.items():
            long_name, units = metadata[name]
            coords[name] = xr.Variable(dim, values, {"long_name": long_name, "units": units})
        axes = {}
    for name, values in axes.items():
        long_name, units = metadata[name]
        coords[name] = xr.Variable(name, values, {"long_name": long_name, "units": units})
    for name, value in scalars.items():
        long_name, units = metadata[name]
        coords[name] = xr.Variable((), np.float64(value), {"long_name": long_name, "units": units})
    coords["oscillator"] = oscillator_coord(n)
    return coords


def grid_metadata(grid: Grid) -> dict[str, tuple[str, str]]:
    """``name -> (long_name, units)`` of the grid's parameters."""
    return {name: (p.long_name, p.units) for name, p in grid.parameters.items()}


def build_dataset(
    axes: Mapping[str, np.ndarray],
    scalars: Mapping[str, float],
    metadata: Mapping[str, tuple[str, str]],
    outputs: Mapping[str, np.ndarray],
    variables: Sequence[Variable],
    config: Mapping[str, object],
    *,
    n: int,
    title: str,
    along: Mapping[str, np.ndarray] | None = None,
) -> xr.Dataset:
    """Assemble a classification Dataset from flat ``(N, ...)`` outputs.

    ``variables`` gives the CF layout of each output (in Dataset order); an output
    without a variable raises a ``KeyError``. ``along``: see :func:`parameter_coords`.
    """
    dims = tuple(axes)
    shape = tuple(len(a) for a in axes.values())
    missing = set(outputs) - {v.name for v in variables}
    if missing:
        raise KeyError(f"outputs {sorted(missing)} have no CF attributes")
    data_vars = {}
    for var in variables:
        if var.name not in outputs:
            continue
        arr = np.asarray(outputs[var.name])
        data_vars[var.name] = xr.Variable(
            (*dims, *var.trailing_dims()), arr.reshape((*shape, *var.trailing_shape(n))), var.attrs
        )
    return xr.Dataset(
        data_vars,
        coords=parameter_coords(axes, scalars, metadata, n, along=along),
        attrs=global_attrs(title, config),
    )
