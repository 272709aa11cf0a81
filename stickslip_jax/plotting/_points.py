"""Points given one by one (``classify_points``): their section and the categorical
scatter that the maps draw for them instead of cells.

A Dataset of points has the single swept dimension ``point`` and each varied parameter
a coordinate along it. A *map* of it draws one marker per point at its ``(x, y)``
parameters, coloured by category as the cells of a grid's map (a scattered sample has
no cells to fill). A one-parameter sample whose values are distinct is a 1-D sweep: its
*strips* are drawn along that parameter as a grid's.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.lines import Line2D

from ._common import FAILED_HATCH_COLOR, OSC_DIM, axis_label, side_legend

__all__ = [
    "POINT_DIM",
    "as_line",
    "categorical_points",
    "failed_crosses",
    "fixed_as_scalars",
    "is_points",
    "marker_size",
    "points_section",
    "varied",
]

#: The dimension of a Dataset of points (``classify_points``).
POINT_DIM = "point"


def is_points(obj: xr.Dataset | xr.DataArray) -> bool:
    """Whether ``obj`` is laid out as points (its swept dimension is ``point``)."""
    return POINT_DIM in obj.dims


def _along(obj: xr.Dataset | xr.DataArray) -> list[Hashable]:
    """The numeric coordinates along ``point`` (the parameters given point by point)."""
    return [
        name
        for name, coord in obj.coords.items()
        if name != POINT_DIM
        and coord.dims == (POINT_DIM,)
        and np.issubdtype(np.asarray(coord.values).dtype, np.number)
    ]


def varied(obj: xr.Dataset | xr.DataArray) -> list[Hashable]:
    """The parameters that vary along ``point`` (more than one value), in order; one
    that takes a single value (points selected on a line) is fixed."""
    return [n for n in _along(obj) if np.unique(np.asarray(obj[n].values)).size > 1]


def fixed_as_scalars(obj: xr.Dataset) -> xr.Dataset:
    """``obj`` with each parameter of a single value along ``point`` a scalar coordinate
    (so that titles quote it as a grid's fixed parameters)."""
    if obj.sizes[POINT_DIM] == 0:
        return obj
    names = varied(obj)
    fixed = [n for n in _along(obj) if n not in names]
    return obj.assign_coords({n: ((), obj[n].values[0], obj[n].attrs) for n in fixed})


def failed_crosses(ax: Axes, xs: np.ndarray, ys: np.ndarray, failed: np.ndarray, size: float):
    """A dark cross over each failed point's marker (the "hatch" of a failed cell), or
    None when no point failed."""
    if not failed.any():
        return None
    return ax.scatter(
        xs[failed], ys[failed], s=size, marker="x", c=FAILED_HATCH_COLOR, linewidths=0.8, zorder=2.1
    )


def as_line(obj: xr.Dataset, x: Hashable | None, name: str) -> tuple[xr.Dataset, Hashable]:
    """Points of one varied parameter (``x``, default that one) with distinct values as
    a 1-D sweep along it: ``point`` swapped for ``x``. Otherwise a ``ValueError``."""
    obj = fixed_as_scalars(obj)
    names = varied(obj)
    if x is None:
        x = "v0" if "v0" in names else (names[0] if names else None)
    if x is None or x not in names:
        raise ValueError(
            f"{name!r} is laid out as points; a 1-D sweep needs one parameter varied along "
            f"`point`, got {names}{'' if x is None else f' (x={x!r})'}"
        )
    others = [n for n in names if n != x]
    if others:
        raise ValueError(
            f"a 1-D sweep of points needs one varied parameter; {name!r} varies {names} "
            f"along `point`: select the points of one line first (e.g. "
            f"ds.where(ds.{others[0]} == ..., drop=True))"
        )
    values = np.asarray(obj[x].values)
    if np.unique(values).size != values.size:
        raise ValueError(f"a 1-D sweep of points needs distinct values of {x!r}")
    # Plain values (a coordinate left by ``reset_index`` of a stacked grid is a view of
    # a pandas MultiIndex, from which xarray would build one again).
    obj = obj.assign_coords({x: (POINT_DIM, np.array(values), obj[x].attrs)})
    return obj.swap_dims({POINT_DIM: x}).drop_vars(POINT_DIM), x


def _check(name: Hashable, arg: str, names: list[Hashable]) -> None:
    if name not in names:
        raise ValueError(f"{arg}={name!r} is not a parameter varied along `point`; varied: {names}")


def points_section(
    sub: xr.Dataset,
    ref: str,
    x: Hashable | None,
    y: Hashable | None,
    *,
    name: str,
    hint: str | None,
) -> tuple[xr.Dataset, Hashable, Hashable, list[Hashable]]:
    """The points of ``sub`` on the axes ``(x, y)`` of a map: ``(sub, x, y, [])``, the
    parameters of a single value along ``point`` made scalar (``x`` default ``v0`` if
    varied, else the first varied parameter; ``y`` the other one when exactly two vary).
    Errors name the variable ``name`` and, for a map of a one-parameter sample, the
    function ``hint`` that draws strips (a 1-D sweep: :func:`as_line`)."""
    sub = fixed_as_scalars(sub)
    names = varied(sub)
    if not names:
        raise ValueError(f"{name!r} is laid out as points, but no parameter varies along `point`")
    if x is None:
        x = "v0" if "v0" in names else names[0]
    _check(x, "x", names)
    if y is None:
        others = [n for n in names if n != x]
        if len(others) != 1:
            extra = "" if others else f"; draw the 1-D sample as strips with {hint or 'strips'}"
            raise ValueError(
                f"cannot infer y: {name!r} varies {names} along `point`; pass y=...{extra}"
            )
        y = others[0]
    elif y == x:
        raise ValueError(f"x and y must differ (both are {x!r})")
    _check(y, "y", names)
    extra = [d for d in sub[ref].dims if d not in (POINT_DIM, OSC_DIM)]
    if extra:
        raise ValueError(f"dimension(s) {extra} besides `point`; select one first")
    return sub, x, y, []


def marker_size(n: int) -> float:
    """Marker area [pt^2] for ``n`` points: 40 for a few, down to 4 for thousands."""
    return float(np.clip(1600.0 / max(n, 1) ** 0.75, 4.0, 40.0))


def categorical_points(
    ax: Axes,
    grid: xr.Dataset,
    x: Hashable,
    y: Hashable,
    cats,
    *,
    legend: bool,
    legend_counts: bool = True,
    legend_extra: Sequence[tuple[Any, str]] = (),
) -> dict[str, Any]:
    """Draw ``cats.codes`` (shape ``(N,)``, NaN = no data) as one marker per point at
    ``(grid[x], grid[y])``: a circle of its category's colour, a failed point a grey
    circle with a dark cross (its "hatch"). Artists as ``categorical_mesh``'s, with
    ``"points"`` (the PathCollection, its face colours in point order) for ``"mesh"``."""
    codes, colors, labels, failed_code = cats
    xs = np.asarray(grid[x].values, dtype=float)
    ys = np.asarray(grid[y].values, dtype=float)
    shown = ~np.isnan(codes)
    face = np.array([to_rgba(c) for c in colors])[codes[shown].astype(int)]
    size = marker_size(int(shown.sum()))
    points = ax.scatter(
        xs[shown], ys[shown], s=size, c=face, edgecolors="0.3", linewidths=0.4, zorder=2
    )
    failed_coll = failed_crosses(ax, xs, ys, codes == failed_code, size)
    ax.set_xlabel(axis_label(grid[x], str(x)))
    ax.set_ylabel(axis_label(grid[y], str(y)))
    ax.margins(0.05)

    categories = [(k, labels[k], to_rgba(colors[k])) for k in range(len(colors))]
    handles: list[Any] = []
    for k, label, colour in categories:
        count = int(np.sum(codes == k))
        if k == failed_code and count == 0:
            continue
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="o",
                markerfacecolor=colour,
                markeredgecolor="0.3",
                markersize=6,
                label=f"{label} ({count})" if legend_counts else label,
            )
        )
    title = "points (count)" if legend_counts else None
    leg = side_legend(ax, handles, legend_extra, legend=legend, title=title)
    return {
        "mesh": None,
        "points": points,
        "failed": failed_coll,
        "legend": leg,
        "legend_handles": handles,
        "categories": categories,
    }
