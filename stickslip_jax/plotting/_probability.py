"""The chaos-probability map of the twin ensemble (``indicators=("ensemble",)``), with
the points of an uncertain verdict marked; strips of it for a one-parameter sweep."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import matplotlib as mpl
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.transforms import offset_copy

from ._common import (
    CIVIDIS,
    FAILED_COLOR,
    FAILED_HATCH,
    FAILED_HATCH_COLOR,
    PlotResult,
    axis_label,
    flag_info,
    new_axes,
    oscillator_values,
    require_vars,
    resolve_oscillator,
    resolve_oscillators,
    select_oscillators,
    with_oscillator_coord,
)
from ._grid import (
    cell_edges,
    cell_positions,
    failed_mask,
    hatch_cells,
    is_one_dimensional,
    map_title,
    prepare_grid,
    strip_axis,
    strip_edges,
)
from ._points import failed_crosses, marker_size

__all__ = ["plot_chaos_probability_map"]


def _probability_points(ax, grid, x, y, prob, failed, cmap):
    """The probabilities of points given one by one as markers at their ``(x, y)``
    (a failed point grey with a dark cross); the PathCollection holds them in order."""
    xs = np.asarray(grid[x].values, dtype=float)
    ys = np.asarray(grid[y].values, dtype=float)
    size = marker_size(prob.size)
    mesh = ax.scatter(
        xs,
        ys,
        s=size,
        c=np.ma.masked_invalid(prob),
        cmap=cmap,
        vmin=0.0,
        vmax=1.0,
        edgecolors="0.3",
        linewidths=0.4,
        plotnonfinite=True,
        zorder=2,
    )
    ax.margins(0.05)
    return mesh, failed_crosses(ax, xs, ys, failed, size)


def plot_chaos_probability_map(
    ds: xr.Dataset,
    oscillator: Any = None,
    *,
    x: Hashable | None = None,
    y: Hashable | None = None,
    ax: Axes | None = None,
    mark_uncertain: bool = True,
    title: str | None = None,
    legend: bool = True,
) -> PlotResult:
    """Map of the chaos probability of one oscillator (the twin ensemble's
    ``chaos_probability``), from 0 (every twin regular, light) to 1 (every twin chaotic,
    dark), with the cells of an uncertain ``chaos_verdict`` marked by open circles.

    A one-parameter sweep (``y=None`` and no swept dimension besides ``x`` of size > 1)
    is drawn as strips instead, one per oscillator along ``x`` (first on top, ticks
    ``"oscillator k"``), like :func:`plot_chaos_strips`.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid(..., indicators=(..., "ensemble"))`` with
        ``chaos_probability`` and (for the circles) ``chaos_verdict``; ``status``
        where present.
    oscillator : int or sequence of int, optional
        Map: which oscillator (default the first), as in :func:`plot_chaos_map`.
        Strips: one label or a list of labels, one strip each in that order (default:
        all when there are at most 4, else the first 4 and a ``UserWarning``), as
        ``oscillators`` of :func:`plot_chaos_strips`.
    x, y, ax, title
        As in :func:`plot_chaos_map`.
    mark_uncertain : bool, default True
        Circle the cells whose ``chaos_verdict`` is ``uncertain``.
    legend : bool, default True
        Legend (uncertain, failed) below the axes and colour bar to their right.

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` is the QuadMesh of the probabilities (NaN where the
        integration failed; strips: one row per oscillator of ``artists["oscillators"]``,
        same order), ``artists["uncertain"]`` the PathCollection of circles (offsets: the
        ``(x, y)`` of the uncertain cells, ``(x, row)`` for strips, ``row`` the index of
        the oscillator) or None, ``artists["failed"]`` the hatched overlay or None,
        ``artists["colorbar"]``.
    """
    needed = ["chaos_probability"] + (["chaos_verdict"] if mark_uncertain else [])
    require_vars(ds, needed, "plot_chaos_probability_map")
    ds = with_oscillator_coord(ds)
    available = oscillator_values(ds)
    strips = is_one_dimensional(ds["chaos_probability"], x, y)
    if strips:
        oscs = resolve_oscillators(available, oscillator, arg="oscillator")
        variables = {name: select_oscillators(ds, name, oscs) for name in needed}
    else:
        oscs = [resolve_oscillator(available, oscillator)]
        variables = {name: select_oscillators(ds, name, oscs[0]) for name in needed}
    grid, x, y, extra = prepare_grid(ds, variables, x, y, strips=strips)
    prob = grid["chaos_probability"].values.astype(float)
    failed = failed_mask(grid, prob.shape)
    prob = np.where(failed, np.nan, prob)

    fig, ax = new_axes(ax, (7.0, 2.2 + 0.45 * len(oscs)) if strips else (7.0, 4.2))
    cmap = CIVIDIS.reversed().with_extremes(bad=FAILED_COLOR)
    points = prob.ndim == 1  # points given one by one: a marker each
    if points:
        mesh, failed_coll = _probability_points(ax, grid, x, y, prob, failed, cmap)
    else:
        xe = cell_edges(grid[x].values, x)
        ye = strip_edges(grid) if strips else cell_edges(grid[y].values, y)
        data = np.ma.masked_invalid(prob)
        mesh = ax.pcolormesh(xe, ye, data, cmap=cmap, vmin=0.0, vmax=1.0, shading="flat")
        ax.set_xlim(xe[0], xe[-1])
        if strips:
            strip_axis(ax, grid, mesh.get_zorder() + 0.2)
        else:
            ax.set_ylim(ye[0], ye[-1])
        failed_coll = hatch_cells(ax, xe, ye, failed, mesh.get_zorder() + 0.1)
    ax.set_xlabel(axis_label(grid[x], str(x)))
    if not strips:
        ax.set_ylabel(axis_label(grid[y], str(y)))

    uncertain = None
    handles: list[Any] = []
    if mark_uncertain:
        values, meanings = flag_info(ds["chaos_verdict"], 3)
        code = values[meanings.index("uncertain")] if "uncertain" in meanings else 1
        cells = (
            np.nan_to_num(grid["chaos_verdict"].values.astype(float), nan=-1) == code
        ) & ~failed
        xs, ys = cell_positions(grid, x, y, cells)
        if points:  # a circle around the marker
            size = 2.5 * marker_size(prob.size)
        else:
            bbox = ax.get_window_extent()
            cell_pt = min(bbox.width / prob.shape[1], bbox.height / prob.shape[0]) * 72 / fig.dpi
            size = float(np.clip(0.6 * cell_pt, 2.0, 8.0)) ** 2
        uncertain = ax.scatter(
            xs,
            ys,
            s=size,
            marker="o",
            facecolors="none",
            edgecolors="#d40000",
            linewidths=1.2,
            zorder=3,
            label="uncertain",
        )
        handles.append(
            Line2D(
                [],
                [],
                ls="none",
                marker="o",
                mfc="none",
                mec="#d40000",
                label=f"uncertain verdict ({int(cells.sum())})",
            )
        )
    if failed.any():
        handles.append(
            Patch(
                facecolor=FAILED_COLOR,
                edgecolor=FAILED_HATCH_COLOR,
                hatch=FAILED_HATCH,
                lw=0.5,
                label=f"failed (status != 0) ({int(failed.sum())})",
            )
        )
    colorbar = fig.colorbar(mesh, ax=ax, pad=0.02) if legend else None
    if colorbar is not None:
        colorbar.set_label(
            "chaos probability\n(fraction of twins with D > alpha)"
            if strips
            else "chaos probability (fraction of twins with D > alpha)"
        )
    leg = None
    if legend and handles:
        # below the tick labels and the x label, a fixed distance whatever the axes height
        lines = ax.get_xlabel().count("\n") + 1
        font_pt = float(mpl.rcParams["font.size"])
        below = offset_copy(ax.transAxes, fig=fig, y=-(2.0 + 1.2 * lines) * font_pt, units="points")
        leg = ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(0.0, 0.0),
            bbox_transform=below,
            borderaxespad=0.0,
            fontsize="small",
            frameon=False,
            ncol=2,
        )
    if title is None:
        title = map_title(
            "chaos probability", oscs[0] if len(oscs) == 1 else None, grid, x, y, extra
        )
    ax.set_title(title, fontsize="medium")
    return PlotResult(
        fig,
        ax,
        {
            "mesh": mesh,
            "uncertain": uncertain,
            "failed": failed_coll,
            "colorbar": colorbar,
            "legend": leg,
            "oscillators": list(oscs),
        },
    )
