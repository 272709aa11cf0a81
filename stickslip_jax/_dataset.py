"""Reductions -> Dataset: the xarray/CF layout of the results.

Each swept parameter is a dimension coordinate named after it, per-oscillator
quantities have an ``oscillator`` dimension ``[1, 2]``, fixed parameters are scalar
coordinates, categories are integers with CF ``flag_values`` / ``flag_meanings``, and
the configuration is stored in netCDF-safe attributes (numbers, strings and a JSON
string; no bools, dicts or None).
"""

from __future__ import annotations

import datetime
import json
from collections.abc import Mapping

import numpy as np
import xarray as xr

from ._grid import Grid
from ._indicators import STATUS_MEANINGS, STICK_CLASS_MEANINGS
from ._model import PARAMETER_ATTRS

__all__ = ["REFERENCE", "VARIABLE_ATTRS", "build_dataset", "global_attrs"]

REFERENCE = (
    "J. Awrejcewicz, L. Dzyubak and C. Grebogi, Estimation of chaotic and regular "
    "(stick-slip and slip-slip) oscillations exhibited by coupled oscillators with dry "
    "friction, Nonlinear Dynamics 42 (2005)"
)


def _flags(meanings: tuple[str, ...]) -> dict:
    return {
        "flag_values": np.arange(len(meanings), dtype=np.int8),
        "flag_meanings": " ".join(meanings),
    }


#: CF attributes of every data variable.
VARIABLE_ATTRS: dict[str, dict] = {
    "amplitude": {
        "long_name": "characteristic vibration amplitude A_i = (max x_i - min x_i) / 2",
        "units": "m",
    },
    "divergence": {
        "long_name": "twin divergence max |x_i - x~_i| / A_i over the analysis window",
        "units": "1",
    },
    "chaotic": {
        "long_name": "chaotic by the twin-trajectory test (divergence > alpha)",
        "units": "1",
        **_flags(("regular", "chaotic")),
    },
    "max_stick_time": {"long_name": "longest stick interval max dt_st,i", "units": "s"},
    "stick_count": {"long_name": "number of stick intervals in the analysis window", "units": "1"},
    "stick_fraction": {
        "long_name": "fraction of the analysis window spent stuck",
        "units": "1",
    },
    "stick_class": {
        "long_name": "stick class by the longest stick interval",
        "units": "1",
        **_flags(STICK_CLASS_MEANINGS),
    },
    "brief_stick": {
        "long_name": "condition (5): v0 max dt_st,i > delta A_i",
        "units": "1",
        **_flags(("false", "true")),
    },
    "hyperchaotic": {
        "long_name": "both oscillators chaotic (hyper-chaos)",
        "units": "1",
        **_flags(("false", "true")),
    },
    "status": {"long_name": "solver status of the point", "units": "1", **_flags(STATUS_MEANINGS)},
    "n_steps": {"long_name": "accepted solver steps, both solves", "units": "1"},
    # Further indicators (stickslip_jax._chaos), present when selected in `indicators`.
    "lyapunov": {
        "long_name": "largest Lyapunov exponent (Benettin, renormalised separation)",
        "units": "s-1",
    },
    "orbit_divergence": {
        "long_name": "phase-aware twin divergence min_tau max |x_i(t + tau) - x~_i(t)| / A_i",
        "units": "1",
    },
    "orbit_chaotic": {
        "long_name": "chaotic by the phase-aware twin test (orbit_divergence > alpha)",
        "units": "1",
        **_flags(("regular", "chaotic")),
    },
    "orbit_phase_shift": {
        "long_name": "phase shift tau of the best alignment, x~(t) ~ x(t + tau)",
        "units": "s",
    },
    "zero_one": {
        "long_name": "0-1 test for chaos K of x_i (Gottwald-Melbourne, correlation method)",
        "units": "1",
        "valid_min": 0.0,
        "valid_max": 1.0,
    },
    "lyapunov_status": {
        "long_name": "solver status of the Lyapunov (Benettin) solve",
        "units": "1",
        **_flags(STATUS_MEANINGS),
    },
    "zero_one_status": {
        "long_name": "solver status of the 0-1 test's solve",
        "units": "1",
        **_flags(STATUS_MEANINGS),
    },
}

PER_OSCILLATOR = (
    "amplitude",
    "divergence",
    "chaotic",
    "max_stick_time",
    "stick_count",
    "stick_fraction",
    "stick_class",
    "brief_stick",
    "orbit_divergence",
    "orbit_chaotic",
    "zero_one",
)


def global_attrs(title: str, config: Mapping[str, object]) -> dict:
    """CF global attributes plus the configuration, netCDF-safe."""
    from . import __version__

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


def parameter_coords(grid: Grid) -> dict[str, xr.Variable]:
    coords: dict[str, xr.Variable] = {}
    for name, values in grid.axes.items():
        long_name, units = PARAMETER_ATTRS[name]
        coords[name] = xr.Variable(name, values, {"long_name": long_name, "units": units})
    for name, value in grid.scalars.items():
        long_name, units = PARAMETER_ATTRS[name]
        coords[name] = xr.Variable((), np.float64(value), {"long_name": long_name, "units": units})
    coords["oscillator"] = xr.Variable(
        "oscillator",
        np.array([1, 2], dtype=np.int32),
        {"long_name": "oscillator (mass) index", "units": "1"},
    )
    return coords


def build_dataset(
    grid: Grid, outputs: Mapping[str, np.ndarray], config: Mapping[str, object], *, title: str
) -> xr.Dataset:
    """Assemble the classification Dataset from flat ``(N, ...)`` outputs."""
    dims = tuple(grid.axes)
    shape = grid.shape
    data_vars = {}
    for name, attrs in VARIABLE_ATTRS.items():
        if name not in outputs:
            continue
        arr = np.asarray(outputs[name])
        if name in PER_OSCILLATOR:
            data_vars[name] = xr.Variable((*dims, "oscillator"), arr.reshape(*shape, 2), attrs)
        else:
            data_vars[name] = xr.Variable(dims, arr.reshape(shape), attrs)
    missing = set(outputs) - set(VARIABLE_ATTRS)
    if missing:
        raise KeyError(f"outputs {sorted(missing)} have no CF attributes")
    return xr.Dataset(data_vars, coords=parameter_coords(grid), attrs=global_attrs(title, config))
