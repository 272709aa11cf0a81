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

from ._common import (
    CIVIDIS,
    FAILED_COLOR,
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
    select_oscillators,
    with_oscillator_coord,
)
from ._grid import Categories, categorical_mesh, failed_mask, map_title, prepare_grid

_BUFFER_DIM = "maximum"


def plot_orbit_diagram(
    ds: xr.Dataset,
    parameter: Hashable | None = None,
    oscillator: Any = None,
    *,
    ax: Axes | None = None,
    chaotic: bool = True,
    title: str | None = None,
    markersize: float = 1.5,
) -> PlotResult:
    """Orbit diagram: the local maxima of ``x_i`` in the window against a swept parameter.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid(..., indicators=("twin", "maxima"))``: ``maxima``
        (swept dims..., oscillator, maximum), and ``chaotic`` (for the colours) and
        ``status`` when present.
    parameter : hashable, optional
        The swept dimension on the horizontal axis (default ``v0`` if swept, else the
        first swept dimension of size > 1); the other swept dimensions must have size 1
        (select a line with ``.sel``).
    oscillator : int, optional
        Which oscillator (a value of the ``oscillator`` coordinate; default the first).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure is created when omitted.
    chaotic : bool, default True
        Colour the maxima of points the twin test calls chaotic (``chaotic == 1``) in
        orange, the others dark; needs ``chaotic`` in ``ds``.
    title : str, optional
        Axes title (default "oscillator i: orbit diagram" and the fixed parameters).
    markersize : float, default 1.5
        Dot size in points.

    Returns
    -------
    PlotResult
        ``artists["regular"]`` and ``artists["chaotic"]`` are the dot collections (the
        second ``None`` without ``chaotic``); their offsets are ``(parameter, maximum)``.
        Failed points (``status != 0``) have no maxima (NaN) and draw nothing.
    """
    require_vars(ds, ["maxima"], "plot_orbit_diagram")
    if chaotic:
        require_vars(ds, ["chaotic"], "plot_orbit_diagram(chaotic=True)")
    ds = with_oscillator_coord(ds)
    osc = resolve_oscillator(oscillator_values(ds), oscillator)
    maxima = select_oscillators(ds, "maxima", osc)
    variables = {"maxima": maxima}
    if chaotic:
        variables["chaotic"] = select_oscillators(ds, "chaotic", osc).broadcast_like(maxima)
    sub = xr.Dataset(variables)
    dims = [d for d in maxima.dims if d != _BUFFER_DIM]
    if not dims:
        raise ValueError("plot_orbit_diagram needs a swept parameter; `maxima` has none")
    x = _line_dim(maxima, parameter, dims)
    others = [d for d in dims if d != x]
    too_big = [d for d in others if sub.sizes[d] > 1]
    if too_big:
        raise ValueError(
            f"plot_orbit_diagram draws one line of parameter {x!r}; select the other swept "
            f"dimension(s) {too_big} first, e.g. ds.sel({', '.join(f'{d}=...' for d in too_big)})"
        )
    sub = sub.isel({d: 0 for d in others}).sortby(x).transpose(x, _BUFFER_DIM)
    values = sub["maxima"].values
    xs = np.broadcast_to(sub[x].values[:, None].astype(float), values.shape)
    is_chaotic = (
        np.nan_to_num(sub["chaotic"].values.astype(float)) != 0
        if chaotic
        else np.zeros(values.shape, bool)
    )
    keep = np.isfinite(values)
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
        ax.legend(loc="best", fontsize="small", markerscale=3.0 / max(markersize, 0.1))
    ax.set_xlabel(axis_label(sub[x], str(x)))
    ax.set_ylabel(f"local maxima of x{osc} [{ds['maxima'].attrs.get('units', 'm')}]")
    if title is None:
        head = f"oscillator {osc}: orbit diagram"
        names = [n for n in ("v0", "T01", "T02") if n != x]
        fixed = param_text(sub, names + [d for d in others if d not in names])
        title = f"{head}\n{fixed}" if fixed else head
    ax.set_title(title, fontsize="medium")
    return PlotResult(fig, ax, {"regular": regular, "chaotic": chaotic_dots, "oscillator": osc})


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
    per oscillator (all of them when ``oscillator`` is None).

    Parameters
    ----------
    ds : xarray.Dataset
        With ``periodicity`` (CF flags) and ``status``.
    oscillator, x, y, ax, title, legend, legend_counts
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
        oscs = oscs_all if oscillator is None else [resolve_oscillator(oscs_all, oscillator)]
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
