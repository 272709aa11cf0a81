"""Orbit (bifurcation) diagrams and periodicity maps, from the ``"maxima"`` indicator.

:func:`plot_orbit_diagram` draws the local maxima of one oscillator's position in the
analysis window as dots against one swept parameter (the classic orbit diagram of
friction-oscillator papers), the dots of points the twin test calls chaotic in a second
colour; :func:`plot_periodicity_map` draws ``periodicity`` (period-n / aperiodic
regular / chaotic) as a categorical map like the stick classes, or as strips for a 1-D
sweep.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection

from ._common import (
    CIVIDIS,
    FAILED_COLOR,
    FAILED_HATCH,
    FAILED_HATCH_COLOR,
    STICK_COLOR,
    TRAJ_COLOR,
    PlotResult,
    axis_label,
    flag_info,
    new_axes,
    oscillator_values,
    param_text,
    require_vars,
    resolve_oscillator,
    resolve_oscillators,
    select_oscillators,
    with_oscillator_coord,
)
from ._grid import (
    Categories,
    categorical_mesh,
    cell_edges,
    failed_mask,
    map_title,
    prepare_grid,
)
from ._points import as_line, is_points

_BUFFER_DIM = "maximum"


def plot_orbit_diagram(
    ds: xr.Dataset,
    parameter: Hashable | None = None,
    oscillator: Any = None,
    *,
    ax: Axes | None = None,
    chaotic: bool | None = None,
    title: str | None = None,
    markersize: float = 1.5,
) -> PlotResult:
    """Orbit diagram: the local maxima of ``x_i`` in the window against a swept parameter.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid(..., indicators=("twin", "maxima"))`` (or
        ``indicators="maxima"`` alone): ``maxima`` (swept dims..., oscillator, maximum),
        and ``chaotic`` (for the colours) and ``status`` when present.
    parameter : hashable, optional
        The swept dimension on the horizontal axis (default ``v0`` if swept, else the
        first swept dimension of size > 1); the other swept dimensions must have size 1
        (select a line with ``.sel``).
    oscillator : int, optional
        Which oscillator (a value of the ``oscillator`` coordinate; default the first).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure is created when omitted.
    chaotic : bool, optional
        Colour the maxima of points the twin test calls chaotic (``chaotic == 1``) in
        orange, the others dark.  By default (None) done when ``chaotic`` is in ``ds``;
        ``True`` requires it, ``False`` draws all maxima dark.
    title : str, optional
        Axes title (default "oscillator i: orbit diagram" and the fixed parameters).
    markersize : float, default 1.5
        Dot size in points.

    Returns
    -------
    PlotResult
        ``artists["regular"]`` and ``artists["chaotic"]`` are the dot collections (the
        second ``None`` without the twin colours); their offsets are ``(parameter,
        maximum)``.  Points whose integration failed (``status != 0``) draw no dots
        (whatever their ``maxima``) but a light grey, cross-hatched vertical band over
        their cell (edges at the midpoints to the neighbouring points), like the failed
        cells of the maps: ``artists["failed"]`` (a PolyCollection, or None when no point
        failed), with a legend entry ``failed (status != 0) (count)``.  The x axis spans
        the cells of every point of the sweep, so that the diagram lines up with the
        strips of :func:`plot_periodicity_map`.
    """
    require_vars(ds, ["maxima"], "plot_orbit_diagram")
    if chaotic:
        require_vars(ds, ["chaotic"], "plot_orbit_diagram(chaotic=True)")
    elif chaotic is None:
        chaotic = "chaotic" in ds.data_vars
    ds = with_oscillator_coord(ds)
    if is_points(ds):  # points of one varied parameter: a 1-D sweep along it
        ds, parameter = as_line(ds, parameter, "maxima")
    osc = resolve_oscillator(oscillator_values(ds), oscillator)
    maxima = select_oscillators(ds, "maxima", osc)
    variables = {"maxima": maxima}
    if chaotic:
        variables["chaotic"] = select_oscillators(ds, "chaotic", osc).broadcast_like(maxima)
    sub = xr.Dataset(variables)
    dims = [d for d in maxima.dims if d != _BUFFER_DIM]
    if not dims:
        raise ValueError("plot_orbit_diagram needs a swept parameter; `maxima` has none")
    if "status" in ds.data_vars:
        sub["status"] = ds["status"].broadcast_like(maxima.isel({_BUFFER_DIM: 0}, drop=True))
    x = _line_dim(maxima, parameter, dims)
    others = [d for d in dims if d != x]
    too_big = [d for d in others if sub.sizes[d] > 1]
    if too_big:
        raise ValueError(
            f"plot_orbit_diagram draws one line of parameter {x!r}; select the other swept "
            f"dimension(s) {too_big} first, e.g. ds.sel({', '.join(f'{d}=...' for d in too_big)})"
        )
    sub = sub.isel({d: 0 for d in others}).sortby(x).transpose(x, ...)
    values = sub["maxima"].transpose(x, _BUFFER_DIM).values
    xv = sub[x].values.astype(float)
    xs = np.broadcast_to(xv[:, None], values.shape)
    failed = failed_mask(sub, xv.shape)
    is_chaotic = (
        np.nan_to_num(sub["chaotic"].transpose(x, _BUFFER_DIM).values.astype(float)) != 0
        if chaotic
        else np.zeros(values.shape, bool)
    )
    keep = np.isfinite(values) & ~failed[:, None]
    fig, ax = new_axes(ax, (7.0, 4.2))
    size = markersize**2
    regular = ax.scatter(
        xs[keep & ~is_chaotic],
        values[keep & ~is_chaotic],
        s=size,
        c=TRAJ_COLOR,
        linewidths=0,
        label="regular (twin test)" if chaotic else "maxima",
    )
    chaotic_dots = None
    if chaotic:
        chaotic_dots = ax.scatter(
            xs[keep & is_chaotic],
            values[keep & is_chaotic],
            s=size,
            c=STICK_COLOR,
            linewidths=0,
            label="chaotic (twin test)",
        )
    xe = cell_edges(xv, x)
    failed_bands = _failed_bands(ax, xe, failed)
    if chaotic or failed_bands is not None:
        ax.legend(loc="best", fontsize="small", markerscale=3.0 / max(markersize, 0.1))
    ax.set_xlim(xe[0], xe[-1])
    ax.set_xlabel(axis_label(sub[x], str(x)))
    ax.set_ylabel(f"local maxima of x{osc} [{ds['maxima'].attrs.get('units', 'm')}]")
    if title is None:
        head = f"oscillator {osc}: orbit diagram"
        names = [n for n in ("v0", "T01", "T02") if n != x]
        fixed = param_text(sub, names + [d for d in others if d not in names])
        title = f"{head}\n{fixed}" if fixed else head
    ax.set_title(title, fontsize="medium")
    return PlotResult(
        fig,
        ax,
        {"regular": regular, "chaotic": chaotic_dots, "failed": failed_bands, "oscillator": osc},
    )


def _failed_bands(ax: Axes, xe: np.ndarray, failed: np.ndarray) -> PolyCollection | None:
    """Full-height hatched bands over the cells ``[xe[i], xe[i + 1]]`` of failed points."""
    if not failed.any():
        return None
    verts = [
        [(xe[i], 0.0), (xe[i + 1], 0.0), (xe[i + 1], 1.0), (xe[i], 1.0)]
        for i in np.flatnonzero(failed)
    ]
    bands = PolyCollection(
        verts,
        transform=ax.get_xaxis_transform(),  # x in data, y in axes fraction
        facecolors=FAILED_COLOR,
        edgecolors=FAILED_HATCH_COLOR,
        linewidths=0.0,
        hatch=FAILED_HATCH,
        zorder=0.5,
        label=f"failed (status != 0) ({int(failed.sum())})",
    )
    ax.add_collection(bands, autolim=False)
    return bands


def _line_dim(maxima: xr.DataArray, parameter, dims) -> Hashable:
    if parameter is not None:
        if parameter not in dims:
            raise ValueError(
                f"parameter={parameter!r} is not a swept dimension of 'maxima'; swept "
                f"dimensions: {dims}"
            )
        return parameter
    if "v0" in dims:
        return "v0"
    big = [d for d in dims if maxima.sizes[d] > 1]
    return (big or dims)[0]


def _periodicity_label(meaning: str) -> str:
    if meaning.startswith("period_"):
        return f"period {meaning.split('_', 1)[1]}"
    return meaning.replace("_", " ")


def plot_periodicity_map(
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
    """Map of the periodicity of one oscillator: period-n, aperiodic regular, chaotic.

    Cells are coloured by ``periodicity`` (from ``classify_grid(..., indicators=("twin",
    "maxima"))``): ``period 1 .. n`` light to dark, then aperiodic regular and chaotic
    (the twin test's verdict where the maxima do not repeat); ``no maxima`` pale. Only
    the period orders that occur get a legend entry. A 1-D sweep is drawn as one strip
    per oscillator, like :func:`plot_chaos_strips`.

    Parameters
    ----------
    ds : xarray.Dataset
        With ``periodicity`` (CF flags) and ``status``.
    oscillator : int or sequence of int, optional
        Map: which oscillator (default the first). Strips: one label or a list of
        labels, one strip each in that order (default: all when there are at most 4,
        else the first 4 and a ``UserWarning``), as ``oscillators`` of
        :func:`plot_chaos_strips`.
    x, y, ax, title, legend, legend_counts
        As in :func:`plot_stick_class_map`.

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` holds the codes of ``artists["categories"]`` (the failed
        cells the last code).
    """
    require_vars(ds, ["periodicity"], "plot_periodicity_map")
    ds = with_oscillator_coord(ds)
    oscs_all = oscillator_values(ds)
    first = ds["periodicity"]
    swept = [d for d in first.dims if d != "oscillator"]
    strips = y is None and sum(first.sizes[d] > 1 for d in swept) <= 1
    if strips:
        oscs = resolve_oscillators(oscs_all, oscillator, arg="oscillator")
        sel = select_oscillators(ds, "periodicity", oscs)
    else:
        oscs = [resolve_oscillator(oscs_all, oscillator)]
        sel = select_oscillators(ds, "periodicity", oscs[0])
    grid, x, y, extra = prepare_grid(ds, {"periodicity": sel}, x, y, strips=strips)
    flag_values, meanings = flag_info(ds["periodicity"], 3)
    vals = grid["periodicity"].values.astype(float)
    present = [k for k, fv in enumerate(flag_values) if np.any(vals == fv)]
    periods = [k for k in present if meanings[k].startswith("period_")]
    order = (
        [k for k in present if meanings[k] == "no_maxima"]
        + periods
        + [k for k in present if meanings[k] in ("aperiodic_regular", "chaotic")]
    )
    codes = np.full(vals.shape, np.nan)
    colors, labels = [], []
    for c, k in enumerate(order):
        codes[vals == flag_values[k]] = c
        m = meanings[k]
        labels.append(_periodicity_label(m))
        if m == "no_maxima":
            colors.append("#f4f1de")
        elif m == "aperiodic_regular":
            colors.append("#56b4e9")
        elif m == "chaotic":
            colors.append(STICK_COLOR)
        else:
            j = periods.index(k)
            colors.append(CIVIDIS(0.95 - 0.85 * j / max(len(periods) - 1, 1)))
    failed_code = len(order)
    codes[failed_mask(grid, codes.shape)] = failed_code
    colors.append(FAILED_COLOR)
    labels.append("failed (status != 0)")
    fig, ax = new_axes(ax, (7.0, 1.6 + 0.45 * len(oscs)) if strips else (7.0, 4.2))
    artists = categorical_mesh(
        ax,
        grid,
        x,
        y,
        Categories(codes, colors, labels, failed_code),
        legend=legend,
        legend_counts=legend_counts,
    )
    if title is None:
        title = map_title("periodicity", oscs[0] if len(oscs) == 1 else None, grid, x, y, extra)
    ax.set_title(title, fontsize="medium")
    artists["oscillators"] = list(oscs)
    return PlotResult(fig, ax, artists)
