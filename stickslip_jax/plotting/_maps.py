"""Classification maps: chaos domains (Figures 3-4) and stick classes (Figures 5-6).

Each kind of panel has one function here, :func:`chaos_panel` and :func:`stick_panel`,
shared by the 2-D *map* of one oscillator (``plot_chaos_map``, ``plot_stick_class_map``),
by the *strip* plot of a 1-D sweep with one band per oscillator (``_strips``) and by the
summary figure (``_classification``).
"""

from __future__ import annotations

import re
from collections.abc import Hashable
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.lines import Line2D

from ._common import (
    CIVIDIS,
    FAILED_COLOR,
    PlotResult,
    flag_info,
    new_axes,
    ordered_colors,
    oscillator_values,
    pale,
    require_vars,
    resolve_oscillator,
    select_oscillators,
    with_oscillator_coord,
)
from ._grid import (
    Categories,
    categorical_mesh,
    cell_positions,
    failed_mask,
    map_title,
    prepare_grid,
)
from ._points import marker_size

_STICK_SYMBOL = r"$\max\,\Delta t_\mathrm{st}$"


def _stick_label(meaning: str) -> str:
    """Human label for a ``stick_class`` flag meaning (``stick_0.5_to_2`` -> 0.5 < ... < 2 s)."""
    if meaning == "slip_slip":
        return "slip-slip (no stick)"
    num = r"([0-9]+(?:\.[0-9]*)?)"
    if m := re.fullmatch(rf"stick_lt_{num}", meaning):
        return f"{_STICK_SYMBOL} < {m[1]} s"
    if m := re.fullmatch(rf"stick_gt_{num}", meaning):
        return f"{_STICK_SYMBOL} > {m[1]} s"
    if m := re.fullmatch(rf"stick_{num}_to_{num}", meaning):
        return f"{m[1]} < {_STICK_SYMBOL} < {m[2]} s"
    return meaning.replace("_", " ")


def _panel_title(kind: str, oscs: list[Any], grid: xr.Dataset, x, y, extra) -> str:
    """Map title; strips name the oscillators on their ticks, unless there is just one."""
    return map_title(kind, oscs[0] if len(oscs) == 1 else None, grid, x, y, extra)


def _selection(ds: xr.Dataset, var: str, oscs: list[Any], strips: bool) -> xr.DataArray:
    return select_oscillators(ds, var, oscs if strips else oscs[0])


def chaos_panel(
    ds: xr.Dataset,
    oscs: list[Any],
    *,
    x: Hashable | None,
    y: Hashable | None,
    ax: Axes | None,
    strips: bool,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Chaos map of ``oscs[0]`` or (``strips``) chaos strips of all ``oscs``."""
    variables = {"chaotic": _selection(ds, "chaotic", oscs, strips)}
    hint = "plot_chaos_strips (or plot_classification)"
    grid, x, y, extra = prepare_grid(ds, variables, x, y, strips=strips, hint=hint)
    vals = grid["chaotic"].values.astype(float)
    codes = np.where(vals != 0, 1.0, 0.0)
    codes[np.isnan(vals)] = np.nan
    codes[failed_mask(grid, codes.shape)] = 2
    colors = [pale(CIVIDIS(0.9), 0.6), CIVIDIS(0.0), FAILED_COLOR]
    labels = ["regular", "chaotic", "failed (status != 0)"]
    fig, ax = new_axes(ax, (6.4, 1.6 + 0.45 * len(oscs)) if strips else (6.4, 4.2))
    artists = categorical_mesh(
        ax,
        grid,
        x,
        y,
        Categories(codes, colors, labels, 2),
        legend=legend,
        legend_counts=legend_counts,
    )
    if title is None:
        title = _panel_title("chaos domains", oscs, grid, x, y, extra)
    ax.set_title(title, fontsize="medium")
    artists["oscillators"] = list(oscs)
    return PlotResult(fig, ax, artists)


def stick_panel(
    ds: xr.Dataset,
    oscs: list[Any],
    *,
    x: Hashable | None,
    y: Hashable | None,
    ax: Axes | None,
    strips: bool,
    show_brief: bool = True,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Stick-class map of ``oscs[0]`` or (``strips``) stick-class strips of all ``oscs``."""
    variables = {"stick_class": _selection(ds, "stick_class", oscs, strips)}
    if show_brief:
        variables["brief_stick"] = _selection(ds, "brief_stick", oscs, strips)
    hint = "plot_stick_class_strips (or plot_classification)"
    grid, x, y, extra = prepare_grid(ds, variables, x, y, strips=strips, hint=hint)

    flag_values, meanings = flag_info(ds["stick_class"], 5)
    n_cls = flag_values.size
    vals = grid["stick_class"].values.astype(float)
    codes = np.full(vals.shape, np.nan)
    for k, fv in enumerate(flag_values):
        codes[vals == fv] = k
    failed = failed_mask(grid, codes.shape)
    codes[failed] = n_cls
    colors = [*ordered_colors(n_cls - 1, 0.95), FAILED_COLOR]
    labels = [_stick_label(m) for m in meanings] + ["failed (status != 0)"]

    fig, ax = new_axes(ax, (7.0, 1.6 + 0.45 * len(oscs)) if strips else (7.0, 4.2))
    brief_cells = np.zeros(vals.shape, dtype=bool)
    legend_extra: list[tuple[Any, str]] = []
    if show_brief:
        brief_class = int(flag_values[1]) if n_cls > 1 else 1
        brief = grid["brief_stick"].values
        brief_cells = (vals == brief_class) & (np.nan_to_num(brief.astype(float)) != 0) & ~failed
        handle = Line2D([], [], ls="none", marker="x", color="black", markersize=6)
        label = (
            f"{_STICK_SYMBOL} < 0.5 s, but\n" + r"$v_0 \max\,\Delta t_\mathrm{st} > \delta A_i$ (5)"
        )
        if legend_counts:
            label += f" ({int(brief_cells.sum())})"
        legend_extra.append((handle, label))
    artists = categorical_mesh(
        ax,
        grid,
        x,
        y,
        Categories(codes, colors, labels, n_cls),
        legend=legend,
        legend_counts=legend_counts,
        legend_extra=legend_extra,
    )
    crosses = None
    if show_brief:
        xs, ys = cell_positions(grid, x, y, brief_cells)
        if vals.ndim == 1:  # points: a cross over the marker
            size = marker_size(vals.size)
        else:
            bbox = ax.get_window_extent()
            ny, nx = vals.shape
            cell_pt = min(bbox.width / nx, bbox.height / ny) * 72 / fig.dpi
            size = float(np.clip(0.7 * cell_pt, 2.0, 7.0)) ** 2
        crosses = ax.scatter(
            xs, ys, s=size, marker="x", c="black", linewidths=0.8, zorder=3, label="condition (5)"
        )
    artists["crosses"] = crosses
    if title is None:
        title = _panel_title("stick classes", oscs, grid, x, y, extra)
    ax.set_title(title, fontsize="medium")
    artists["oscillators"] = list(oscs)
    return PlotResult(fig, ax, artists)


def require_stick(ds: xr.Dataset, show_brief: bool, what: str) -> None:
    """``stick_class`` must be present, and ``brief_stick`` too for the crosses."""
    require_vars(ds, ["stick_class"], what)
    if show_brief:
        require_vars(ds, ["brief_stick"], f"{what}(show_brief=True)")


# ---------------------------------------------------------------------------------------
# public maps (2-D sections)
# ---------------------------------------------------------------------------------------


def plot_chaos_map(
    ds: xr.Dataset,
    oscillator: Any = None,
    *,
    x: Hashable | None = None,
    y: Hashable | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Map of chaotic / regular vibration of one oscillator (paper Figures 3 and 4).

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` with variables ``chaotic`` (swept dims...,
        oscillator) and ``status`` (swept dims...), or of ``classify_points``
        (dimension ``point``: one marker per point, see the package docstring).
    oscillator : int, optional
        Which oscillator, any value of the ``oscillator`` coordinate (default: the first;
        for the paper's pair, 1 -> panel (a), 2 -> panel (b) of Figures 3-4).
    x : hashable, optional
        Swept dimension on the horizontal axis (default ``v0`` if swept, else the first
        swept dimension of size > 1; for points a varied parameter, default ``v0`` if
        it varies, else the first).
    y : hashable, optional
        Swept dimension on the vertical axis.  Inferred when exactly one other swept
        dimension of size > 1 remains (e.g. ``T01`` for Figure 3, ``T02`` for Figure 4).
        Further swept dimensions must be of size 1 (select a section with ``.sel``).
        For a 1-D sweep use :func:`plot_chaos_strips`.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure is created when omitted.
    title : str, optional
        Axes title; by default "oscillator i: chaos domains" plus the fixed section
        parameters (e.g. ``T02 = 19.62 N``).  Pass ``""`` for none.
    legend : bool, default True
        Draw a legend to the right of the axes.
    legend_counts : bool, default True
        Append the number of cells of each category to the legend labels.

    Returns
    -------
    PlotResult
        ``(fig, ax, artists)``; ``artists["mesh"]`` is the QuadMesh whose array holds
        the category codes of ``artists["categories"]`` (0 regular, 1 chaotic, 2 failed),
        ``artists["failed"]`` the hatched overlay of failed cells (or None). For points:
        ``artists["points"]`` the markers (offsets ``(x, y)``, face colours those of the
        categories, in point order), ``artists["failed"]`` the crosses of the failed
        points (or None), ``artists["mesh"]`` None.

    Raises
    ------
    ValueError
        If a variable, the oscillator or a swept dimension is missing, or if more than two
        swept dimensions of size > 1 remain.

    Notes
    -----
    Cells whose integration did not finish cleanly (``status != 0``) are drawn as
    "failed" and never as regular or chaotic.  Cell edges lie at coordinate midpoints,
    so non-uniform grids are drawn faithfully.
    """
    require_vars(ds, ["chaotic"], "plot_chaos_map")
    ds = with_oscillator_coord(ds)
    osc = resolve_oscillator(oscillator_values(ds), oscillator)
    return chaos_panel(
        ds,
        [osc],
        x=x,
        y=y,
        ax=ax,
        strips=False,
        title=title,
        legend=legend,
        legend_counts=legend_counts,
    )


def plot_stick_class_map(
    ds: xr.Dataset,
    oscillator: Any = None,
    *,
    x: Hashable | None = None,
    y: Hashable | None = None,
    ax: Axes | None = None,
    show_brief: bool = True,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Map of stick-slip / slip-slip classes of one oscillator (paper Figures 5 and 6).

    Cells are coloured by ``stick_class`` (0 slip-slip, 1 ``max dt_st < 0.5``, 2
    ``0.5..2``, 3 ``2..5``, 4 ``> 5`` s), light to dark.  As in the paper, crosses mark the
    cells of class 1 where the control condition (5), ``v0 max dt_st > delta A_i``, holds
    (``brief_stick == 1``): the stick is brief but its segment on the phase plane exceeds
    ``delta A_i``.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` with ``stick_class``, ``brief_stick`` (for the
        crosses) and ``status``.
    oscillator : int, optional
        Which oscillator (default: the first; panel (a) or (b) of Figures 5-6).
    x, y, ax, title, legend, legend_counts
        As in :func:`plot_chaos_map`.
    show_brief : bool, default True
        Draw the crosses of condition (5).

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` holds the class codes (failed cells get code 5),
        ``artists["crosses"]`` is the PathCollection of crosses (or None), whose offsets
        are the ``(x, y)`` coordinates of the marked cells.
    """
    require_stick(ds, show_brief, "plot_stick_class_map")
    ds = with_oscillator_coord(ds)
    osc = resolve_oscillator(oscillator_values(ds), oscillator)
    return stick_panel(
        ds,
        [osc],
        x=x,
        y=y,
        ax=ax,
        strips=False,
        show_brief=show_brief,
        title=title,
        legend=legend,
        legend_counts=legend_counts,
    )
