"""Parameters -> grid: validation of user input and the flattened batch of points.

All checks here are plain Python/NumPy on concrete values, before anything is traced;
each error names the offending argument.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ._model import DEFAULT_PARAMETERS, PARAMETER_NAMES, POSITIVE_PARAMETERS

__all__ = ["Grid", "check_fraction", "check_protocol", "make_grid"]


@dataclass(frozen=True)
class Grid:
    """A parameter grid: swept axes (dimension coordinates) and fixed scalars.

    ``points`` maps every parameter name to a flat ``(N,)`` float64 array in C order of
    the swept axes (the first swept parameter varies slowest).
    """

    axes: dict[str, np.ndarray]
    scalars: dict[str, float]
    points: dict[str, np.ndarray]

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes.values())

    @property
    def size(self) -> int:
        return math.prod(self.shape)


def _as_values(name: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`{name}` must be a real number or a 1-D array, got {value!r}.") from e
    if arr.ndim > 1:
        raise ValueError(f"`{name}` must be a scalar or a 1-D array, got shape {arr.shape}.")
    if arr.ndim == 1 and arr.size == 0:
        raise ValueError(f"`{name}` is an empty grid; give at least one value.")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {value!r}.")
    if name in POSITIVE_PARAMETERS:
        if np.any(arr <= 0):
            raise ValueError(f"`{name}` must be positive, got {value!r}.")
    elif np.any(arr < 0):
        raise ValueError(f"`{name}` must be non-negative, got {value!r}.")
    if arr.ndim == 1 and len(np.unique(arr)) != arr.size:
        raise ValueError(f"`{name}` has repeated grid values; give each value once.")
    return arr


def make_grid(values: Mapping[str, object]) -> Grid:
    """Validate the model parameters and build the grid.

    ``values`` maps parameter names (see ``PARAMETER_NAMES``) to a scalar or a 1-D
    array; missing names take the paper's defaults. A 1-D array (even of length one)
    becomes a swept axis; a scalar stays fixed.
    """
    unknown = set(values) - set(PARAMETER_NAMES)
    if unknown:
        raise ValueError(f"Unknown model parameter(s) {sorted(unknown)}.")
    axes: dict[str, np.ndarray] = {}
    scalars: dict[str, float] = {}
    for name in PARAMETER_NAMES:
        arr = _as_values(name, values.get(name, DEFAULT_PARAMETERS[name]))
        if arr.ndim == 1:
            axes[name] = arr
        else:
            scalars[name] = float(arr)
    mesh = np.meshgrid(*axes.values(), indexing="ij") if axes else []
    size = math.prod(len(a) for a in axes.values())
    points = {name: m.reshape(-1) for name, m in zip(axes, mesh, strict=True)}
    for name, val in scalars.items():
        points[name] = np.full((size,), val)
    return Grid(axes=axes, scalars=scalars, points=points)


def check_fraction(name: str, value: float) -> float:
    """A number strictly inside ``(0, 1)``."""
    try:
        value = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`{name}` must be a number in (0, 1), got {value!r}.") from e
    if not (math.isfinite(value) and 0 < value < 1):
        raise ValueError(f"`{name}` must lie strictly between 0 and 1, got {value!r}.")
    return value


def check_protocol(
    *,
    y0,
    t_end: float,
    t_transient: float | None,
    perturbation: float | None = None,
) -> tuple[np.ndarray, float, float]:
    """Check the initial state, time span and twin perturbation."""
    y0_arr = np.asarray(y0, dtype=np.float64)
    if y0_arr.shape != (4,) or not np.all(np.isfinite(y0_arr)):
        raise ValueError(f"`y0` must be 4 finite numbers (x1, x1', x2, x2'), got {y0!r}.")
    t_end = float(t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"`t_end` must be positive and finite, got {t_end!r}.")
    if t_transient is None:
        t_transient = 0.0
    else:
        t_transient = float(t_transient)
        if not (math.isfinite(t_transient) and 0 < t_transient < t_end):
            raise ValueError(
                f"`t_transient` must lie inside (0, t_end) = (0, {t_end}), got {t_transient!r}."
            )
    if perturbation is not None:
        perturbation = float(perturbation)
        if not (math.isfinite(perturbation) and 0 < perturbation <= 0.1):
            raise ValueError(
                "`perturbation` (relative size of the twin's initial offset) must be small: "
                f"in (0, 0.1], got {perturbation!r}."
            )
    return y0_arr, t_end, t_transient
