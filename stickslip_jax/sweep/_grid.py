"""Parameters -> grid: the swept axes of a system's parameters and the flat batch of points.

All checks here are plain Python/NumPy on concrete values, before anything is traced;
each error names the offending argument.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..models import AbstractBeltSystem, parameter_values, with_parameters
from ..models._parameters import Parameter, check_parameter_values

__all__ = ["Grid", "make_grid", "make_points", "template_of"]


@dataclass(frozen=True)
class Grid:
    """A parameter grid of a system: swept axes (dimension coordinates) and fixed values.

    - ``axes``: the swept parameters, in the system's parameter order, each a 1-D array.
    - ``scalars``: every other parameter at its fixed value.
    - ``points``: every parameter as a flat ``(N,)`` float64 array in C order of the
      swept axes (the first swept parameter varies slowest).
    - ``parameters``: the system's :class:`~stickslip_jax.models.Parameter` metadata.
    - ``varied``: ``None`` for a grid; for points given one by one
      (:func:`make_points`), the parameters that vary along the single axis ``point``.
    """

    axes: dict[str, np.ndarray]
    scalars: dict[str, float]
    points: dict[str, np.ndarray]
    parameters: dict[str, Parameter]
    varied: tuple[str, ...] | None = None

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(a) for a in self.axes.values())

    @property
    def size(self) -> int:
        return math.prod(self.shape)


def _as_values(name: str, value, *, grid: bool = True) -> np.ndarray:
    kind = value.dtype.kind if hasattr(value, "dtype") else np.asarray(value).dtype.kind
    if isinstance(value, bool) or kind in "bUS":
        # numpy reads True as 1.0 and "0.3" as 0.3: a mistake, not a value.
        raise ValueError(f"`{name}` must be a real number or a 1-D array, got {value!r}.")
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`{name}` must be a real number or a 1-D array, got {value!r}.") from e
    if arr.ndim > 1:
        raise ValueError(f"`{name}` must be a scalar or a 1-D array, got shape {arr.shape}.")
    if arr.ndim == 1 and arr.size == 0:
        raise ValueError(f"`{name}` is empty; give at least one value.")
    if grid and arr.ndim == 1 and len(np.unique(arr)) != arr.size:
        raise ValueError(f"`{name}` has repeated grid values; give each value once.")
    return arr


def _check_names(system: AbstractBeltSystem, values: Mapping[str, object]) -> None:
    params = system.parameters()
    unknown = [k for k in values if k not in params]
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {unknown} of {type(system).__name__}; its parameters are "
            f"{', '.join(params)}."
        )


def make_grid(system: AbstractBeltSystem, values: Mapping[str, object]) -> Grid:
    """Validate parameter values of ``system`` and build the grid.

    ``values`` maps parameter names (``system.parameters()``) to a scalar or a 1-D
    array; missing names keep the system's values. A 1-D array (even of length one)
    becomes a swept axis; a scalar stays fixed. Unknown names raise a ``ValueError``
    listing the system's parameters; values outside a parameter's bounds a
    ``ValueError`` naming it.
    """
    params = system.parameters()
    _check_names(system, values)
    current = parameter_values(system)
    arrays = {name: _as_values(name, values.get(name, current[name])) for name in params}
    check_parameter_values(system, arrays)
    axes = {name: a for name, a in arrays.items() if a.ndim == 1}
    scalars = {name: float(a) for name, a in arrays.items() if a.ndim == 0}
    mesh = np.meshgrid(*axes.values(), indexing="ij") if axes else []
    size = math.prod(len(a) for a in axes.values())
    points = {name: m.reshape(-1) for name, m in zip(axes, mesh, strict=True)}
    points.update({name: np.full((size,), val) for name, val in scalars.items()})
    points = {name: points[name] for name in params}
    return Grid(axes=axes, scalars=scalars, points=points, parameters=params)


def make_points(system: AbstractBeltSystem, values: Mapping[str, object]) -> Grid:
    """Validate parameter values of ``system`` given point by point, not as a grid.

    ``values`` maps parameter names to a scalar (fixed at every point) or a 1-D array;
    all the arrays have one length ``N`` and the ``k``-th point takes the ``k``-th entry
    of each (zipped, not crossed; points may repeat). The :class:`Grid` returned has one
    axis, ``point`` (``0 .. N - 1``), and ``points`` in that order; the varied
    parameters are in ``points`` and named in ``varied``. Errors as
    :func:`make_grid`'s, and a ``ValueError`` naming the lengths when they differ.
    """
    params = system.parameters()
    _check_names(system, values)
    current = parameter_values(system)
    arrays = {
        name: _as_values(name, values.get(name, current[name]), grid=False) for name in params
    }
    check_parameter_values(system, arrays)
    varied = {name: a for name, a in arrays.items() if a.ndim == 1}
    lengths = {name: len(a) for name, a in varied.items()}
    if len(set(lengths.values())) > 1:
        raise ValueError(
            f"the parameters given point by point must have one length, got {lengths}."
        )
    size = next(iter(lengths.values()), 1)
    scalars = {name: float(a) for name, a in arrays.items() if a.ndim == 0}
    points = {
        name: varied[name] if name in varied else np.full((size,), scalars[name]) for name in params
    }
    return Grid(
        axes={"point": np.arange(size, dtype=np.int64)},
        scalars=scalars,
        points=points,
        parameters=params,
        varied=tuple(varied),
    )


def template_of(system: AbstractBeltSystem) -> AbstractBeltSystem:
    """``system`` with every parameter set to the placeholder ``0.0``.

    A sweep passes the template to its compiled batch function and the parameter values
    separately (traced), so a new system of the same structure (other values) reuses
    the compiled function.
    """
    return with_parameters(system, dict.fromkeys(system.parameters(), 0.0))
