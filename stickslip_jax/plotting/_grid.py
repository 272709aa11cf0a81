"""Grid geometry and the categorical mesh shared by the classification maps and strips.

A *map* draws one oscillator over two swept parameters ``(y, x)``; a *strip* plot draws a
one-parameter sweep as one coloured band per oscillator (rows, first oscillator on top)
along ``x``.  Both are a :class:`~matplotlib.collections.QuadMesh` of integer category
codes whose cell edges lie at the coordinate midpoints.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Any, NamedTuple

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection, QuadMesh
from matplotlib.colors import BoundaryNorm, ListedColormap, to_rgba
from matplotlib.patches import Patch

from ._common import (
    FAILED_HATCH,
    FAILED_HATCH_COLOR,
    OSC_DIM,
    SECTION_PARAMS,
    axis_label,
    param_text,
    side_legend,
)
from ._points import (
    POINT_DIM,
    as_line,
    categorical_points,
    is_points,
    points_section,
    varied,
)


class Categories(NamedTuple):
    """Integer ``codes`` (NaN = no data) with one colour and label per code."""

    codes: np.ndarray
    colors: list[Any]
    labels: list[str]
    failed_code: int


def cell_edges(values: np.ndarray, name: Hashable) -> np.ndarray:
    """Cell edges at the midpoints of sorted coordinate values (extrapolated at the ends).

    A size-1 coordinate gets a cell of half-width 5 % of its value (0.5 if it is zero).
    """
    v = np.asarray(values, dtype=float)
    if v.ndim != 1 or v.size == 0:
        raise ValueError(f"coordinate {name!r} must be 1-D and non-empty")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"coordinate {name!r} contains non-finite values")
    if v.size == 1:
        half = 0.05 * abs(v[0]) or 0.5
        return np.array([v[0] - half, v[0] + half])
    d = np.diff(v)
    if np.any(d <= 0):
        raise ValueError(f"coordinate {name!r} has duplicated values; cannot build cells")
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[v[0] - 0.5 * d[0]], mid, [v[-1] + 0.5 * d[-1]]])


def swept_dims(da: xr.DataArray) -> list[Hashable]:
    return [d for d in da.dims if d != OSC_DIM]


def _check_dim(name: Hashable, arg: str, dims: list[Hashable], sub: xr.Dataset, ref: str):
    if name not in dims:
        hint = " (it is a scalar coordinate: it was selected away)" if name in sub.coords else ""
        if name in sub.coords and sub[name].ndim:
            hint = f" (it is a coordinate along {list(sub[name].dims)})"
        raise ValueError(
            f"{arg}={name!r} is not a swept dimension of {ref!r}{hint}; swept dimensions: {dims}"
        )


def resolve_x(da: xr.DataArray, x: Hashable | None, name: Hashable | None = None) -> Hashable:
    """``x``, or by default ``v0`` if swept, else the first swept dimension of size > 1.

    ``name`` is the variable named in the error (default ``da.name``).
    """
    if x is not None:
        return x
    dims = swept_dims(da)
    if not dims:
        raise ValueError(f"{name or da.name!r} has no swept dimension to draw along x")
    if "v0" in dims:
        return "v0"
    big = [d for d in dims if da.sizes[d] > 1]
    return (big or dims)[0]


def is_one_dimensional(da: xr.DataArray, x: Hashable | None, y: Hashable | None) -> bool:
    """True when ``y`` is None and no swept dimension besides ``x`` has more than 1 value."""
    if y is not None:
        return False
    if is_points(da):
        return len(varied(da)) <= 1
    x = resolve_x(da, x)
    return all(da.sizes[d] == 1 for d in swept_dims(da) if d != x)


#: Where a 1-D sweep is drawn, named when a map is asked of one (no ``strips=`` hint).
_STRIPS_HINT = "plot_chaos_strips, plot_stick_class_strips or plot_classification"


def _infer_y(
    sub: xr.Dataset, name: str, x: Hashable, others: list[Hashable], hint: str | None
) -> Hashable:
    big = [d for d in others if sub.sizes[d] > 1]
    if len(big) == 1:
        return big[0]
    if not big and len(others) == 1:
        return others[0]
    if not others:
        raise ValueError(
            f"cannot infer y: {name!r} has only one swept dimension ({x!r}); a map needs 2; "
            f"draw a 1-D sweep as strips with {hint or _STRIPS_HINT}"
        )
    raise ValueError(
        f"cannot infer y: several swept dimensions remain besides x={x!r}: "
        f"{big or others}; pass y=... and select the others with .sel(...)"
    )


def section(
    sub: xr.Dataset,
    ref: str,
    x: Hashable | None,
    y: Hashable | None,
    *,
    strips: bool = False,
    name: str | None = None,
    hint: str | None = None,
) -> tuple[xr.Dataset, Hashable, Hashable | None, list[Hashable]]:
    """Reduce ``sub`` to the grid ``(y, x)`` (maps) or ``(oscillator, x)`` (strips).

    Swept dimensions of ``ref`` other than ``x`` (and ``y``) must have size 1: they are
    squeezed, returned in ``extra`` and quoted in the title; otherwise a ``ValueError``
    names them.  The result is sorted along the swept coordinates; the oscillator order
    of a strip plot is kept as given.  Errors name the Dataset variable ``name`` (default
    ``ref``) and, for a map asked of a 1-D sweep, the function ``hint`` that draws strips.
    """
    name = name or ref
    if is_points(sub[ref]) and not strips:
        return points_section(sub, ref, x, y, name=name, hint=hint)
    if is_points(sub[ref]):  # one varied parameter of distinct values: a 1-D grid
        sub, x = as_line(sub, x, name)
    dims = swept_dims(sub[ref])
    x = resolve_x(sub[ref], x, name)
    _check_dim(x, "x", dims, sub, name)
    others = [d for d in dims if d != x]
    if strips:
        y = None
    elif y is None:
        y = _infer_y(sub, name, x, others, hint)
    elif y == x:
        raise ValueError(f"x and y must differ (both are {x!r})")
    else:
        _check_dim(y, "y", dims, sub, name)
    extra = [d for d in dims if d not in (x, y)]
    too_big = {d: sub.sizes[d] for d in extra if sub.sizes[d] > 1}
    if too_big:
        sel = ", ".join(f"{d}=..." for d in too_big)
        axes = f"x={x!r}" if y is None else f"x={x!r}, y={y!r}"
        raise ValueError(
            f"extra swept dimension(s) {list(too_big)} (sizes {list(too_big.values())}) besides "
            f"{axes}; select a section first, e.g. ds.sel({sel})"
        )
    sub = sub.isel({d: 0 for d in extra})
    for name in (x,) if y is None else (x, y):
        if not np.issubdtype(np.asarray(sub[name].values).dtype, np.number):
            raise ValueError(f"coordinate {name!r} must be numeric to draw cells")
    if y is None:
        return sub.sortby(x).transpose(OSC_DIM, x, ...), x, None, extra
    return sub.sortby([x, y]).transpose(y, x, ...), x, y, extra


def prepare_grid(
    ds: xr.Dataset,
    variables: dict[str, xr.DataArray],
    x: Hashable | None,
    y: Hashable | None,
    *,
    strips: bool = False,
    name: str | None = None,
    hint: str | None = None,
) -> tuple[xr.Dataset, Hashable, Hashable | None, list[Hashable]]:
    """Collect ``variables`` (first one is the reference) and ``status`` on the grid.

    ``name`` is the Dataset variable the reference comes from (for the errors, when the
    key is an internal one such as ``chaotic0``), ``hint`` the function that draws a
    1-D sweep of it as strips; see :func:`section`.
    """
    ref = next(iter(variables))
    sub = xr.Dataset(variables)
    if "status" in ds.data_vars:
        sub["status"] = ds["status"].broadcast_like(variables[ref])
    return section(sub, ref, x, y, strips=strips, name=name, hint=hint)


def failed_mask(grid: xr.Dataset, shape: tuple[int, ...]) -> np.ndarray:
    """Cells whose integration failed (``status != 0``); none when ``status`` is absent."""
    if "status" not in grid:
        return np.zeros(shape, dtype=bool)
    status = grid["status"].values.astype(float)
    return (status != 0) & ~np.isnan(status)


def cell_positions(
    grid: xr.Dataset, x: Hashable, y: Hashable | None, cells: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Data coordinates of the cells where ``cells`` (``(ny, nx)``) is True.

    For strips the vertical coordinate is the row index of the oscillator.
    """
    if cells.ndim == 1:  # points (``classify_points``): each at its own (x, y)
        return grid[x].values[cells].astype(float), grid[y].values[cells].astype(float)
    jj, ii = np.nonzero(cells)
    xs = grid[x].values[ii].astype(float)
    ys = jj.astype(float) if y is None else grid[y].values[jj].astype(float)
    return xs, ys


def strip_edges(grid: xr.Dataset) -> np.ndarray:
    """Row edges of a strip plot: one row per oscillator of ``grid``, centred on 0, 1, ..."""
    return np.arange(grid.sizes[OSC_DIM] + 1) - 0.5


def strip_axis(ax: Axes, grid: xr.Dataset, zorder: float) -> None:
    """The y axis of a strip plot: first oscillator on top, ticks ``"oscillator k"``,
    white gaps (at ``zorder``) between neighbouring strips."""
    ye = strip_edges(grid)
    ax.set_ylim(ye[-1], ye[0])
    ax.set_yticks(np.arange(ye.size - 1))
    ax.set_yticklabels([f"oscillator {o}" for o in grid[OSC_DIM].values.tolist()])
    ax.tick_params(axis="y", length=0)
    for edge in ye[1:-1]:
        ax.axhline(edge, color="white", lw=2.0, zorder=zorder)


def hatch_cells(
    ax: Axes, xe: np.ndarray, ye: np.ndarray, cells: np.ndarray, zorder: float
) -> PolyCollection | None:
    """The failed-cell hatch over the cells where ``cells`` (``(ny, nx)``) is True."""
    if not cells.any():
        return None
    jj, ii = np.nonzero(cells)
    verts = [
        [(xe[i], ye[j]), (xe[i + 1], ye[j]), (xe[i + 1], ye[j + 1]), (xe[i], ye[j + 1])]
        for j, i in zip(jj, ii, strict=True)
    ]
    coll = PolyCollection(
        verts,
        facecolors="none",
        edgecolors=FAILED_HATCH_COLOR,
        linewidths=0.0,
        hatch=FAILED_HATCH,
        zorder=zorder,
    )
    ax.add_collection(coll, autolim=False)
    return coll


def categorical_mesh(
    ax: Axes,
    grid: xr.Dataset,
    x: Hashable,
    y: Hashable | None,
    cats: Categories,
    *,
    legend: bool,
    legend_counts: bool = True,
    legend_extra: Sequence[tuple[Any, str]] = (),
) -> dict[str, Any]:
    """Draw ``cats.codes`` (``(ny, nx)``, NaN = no data) as a categorical QuadMesh.

    With ``y=None`` the rows are the oscillators of ``grid`` (strips, first on top, tick
    labels ``"oscillator k"``).  Cells of ``cats.failed_code`` get a hatched overlay.
    Points given one by one (``grid`` along ``point``) are drawn as markers instead
    (:func:`~stickslip_jax.plotting._points.categorical_points`).
    """
    if y is not None and grid[x].dims == (POINT_DIM,):
        return categorical_points(
            ax,
            grid,
            x,
            y,
            cats,
            legend=legend,
            legend_counts=legend_counts,
            legend_extra=legend_extra,
        )
    codes, colors, labels, failed_code = cats
    xe = cell_edges(grid[x].values, x)
    rows = None if y is None else grid[y].values
    ye = strip_edges(grid) if rows is None else cell_edges(rows, y)
    n = len(colors)
    cmap = ListedColormap(list(colors), name="categories").with_extremes(bad=(1.0, 1.0, 1.0, 0.0))
    norm = BoundaryNorm(np.arange(n + 1) - 0.5, n)
    data = np.ma.masked_invalid(codes.astype(float))
    mesh: QuadMesh = ax.pcolormesh(
        xe, ye, data, cmap=cmap, norm=norm, shading="flat", edgecolors="none"
    )
    ax.set_xlim(xe[0], xe[-1])
    ax.set_xlabel(axis_label(grid[x], str(x)))
    if y is None:
        strip_axis(ax, grid, mesh.get_zorder() + 0.2)
    else:
        ax.set_ylim(ye[0], ye[-1])
        ax.set_ylabel(axis_label(grid[y], str(y)))

    failed_coll = hatch_cells(ax, xe, ye, codes == failed_code, mesh.get_zorder() + 0.1)

    categories = [(k, labels[k], to_rgba(colors[k])) for k in range(n)]
    handles: list[Any] = []
    for k, label, rgba in categories:
        count = int(np.sum(codes == k))
        text = f"{label} ({count})" if legend_counts else label
        if k == failed_code:
            if count == 0:
                continue
            handles.append(
                Patch(
                    facecolor=rgba,
                    edgecolor=FAILED_HATCH_COLOR,
                    hatch=FAILED_HATCH,
                    lw=0.5,
                    label=text,
                )
            )
        else:
            handles.append(Patch(facecolor=rgba, edgecolor="0.3", lw=0.5, label=text))
    title = "cells (count)" if legend_counts else None
    leg = side_legend(ax, handles, legend_extra, legend=legend, title=title)
    return {
        "mesh": mesh,
        "failed": failed_coll,
        "legend": leg,
        "legend_handles": handles,
        "categories": categories,
    }


def map_title(
    kind: str,
    oscillator: Any,
    grid: xr.Dataset,
    x: Hashable,
    y: Hashable | None,
    extra: Sequence[Hashable],
) -> str:
    """Title with the fixed section parameters (paper: "in the section T02 = 19.62")."""
    head = f"oscillator {oscillator}: {kind}" if oscillator is not None else kind
    names = [p for p in SECTION_PARAMS if p not in (x, y)]
    section_text = param_text(grid, names + [d for d in extra if d not in names])
    return f"{head}\n{section_text}" if section_text else head
