"""Trajectories of ``simulate``: phase portraits (paper Figures 7-13) and time histories."""

from __future__ import annotations

import math
from collections.abc import Hashable, Sequence
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.axes import Axes

from ._common import (
    BELT_COLOR,
    OSC_DIM,
    SECTION_PARAMS,
    STICK_COLOR,
    TIME_DIM,
    TRAJ_COLOR,
    PlotResult,
    axis_label,
    flag_info,
    fmt_value,
    is_label,
    new_axes,
    osc_style,
    oscillator_values,
    param_text,
    require_vars,
    resolve_oscillators,
    with_oscillator_coord,
)

#: Most phase-portrait panels per row.
_MAX_COLUMNS = 4


def _single_trajectory(
    traj: xr.Dataset, required: Sequence[str], optional: Sequence[str], what: str
) -> xr.Dataset:
    """Check dims ``(oscillator, time)``; squeeze size-1 batch dims, reject bigger ones.

    A trajectory without ``oscillator`` dimension is the one of the oscillator named by
    its scalar ``oscillator`` coordinate (``traj.sel(oscillator=k)``), else of oscillator
    1; an ``oscillator`` dimension without coordinate is labelled ``1..n``.
    """
    require_vars(traj, required, what)
    present = list(required) + [v for v in optional if v in traj.data_vars]
    extra: dict[Hashable, int] = {}
    for v in present:
        if TIME_DIM not in traj[v].dims:
            raise ValueError(
                f"{what}: variable {v!r} has no {TIME_DIM!r} dimension (dims: {traj[v].dims})"
            )
        for d in traj[v].dims:
            if d not in (OSC_DIM, TIME_DIM):
                extra[d] = traj.sizes[d]
    too_big = {d: n for d, n in extra.items() if n > 1}
    if too_big:
        sel = ", ".join(f"{d}=..." for d in too_big)
        raise ValueError(
            f"{what} needs a single trajectory, but extra batch dimension(s) {list(too_big)} "
            f"(sizes {list(too_big.values())}) remain; select one with traj.sel({sel})"
        )
    traj = traj.isel({d: 0 for d in extra})
    if OSC_DIM not in traj.dims:
        dim = OSC_DIM if OSC_DIM in traj.coords else {OSC_DIM: [1]}
        traj = traj.assign({v: traj[v].expand_dims(dim) for v in present})
    return with_oscillator_coord(traj)


def _scalar(traj: xr.Dataset, name: str) -> float | None:
    if name in traj.coords or name in traj.data_vars:
        val = traj[name]
        if val.ndim != 0:
            raise ValueError(f"{name!r} must be a scalar for a single trajectory (dims {val.dims})")
        return float(val.values)
    if name in traj.attrs:
        return float(np.asarray(traj.attrs[name]))
    return None


def _units_suffix(obj: xr.Dataset, name: str) -> str:
    units = obj[name].attrs.get("units", "") if name in obj.variables else ""
    return f" {units}" if units else ""


def _osc_sel(da: xr.DataArray, oscillator: Any) -> xr.DataArray:
    if OSC_DIM not in da.dims:
        return da
    return da.sel({OSC_DIM: oscillator})


def _panel_axes(ax: Any, n: int) -> tuple[Any, list[Axes]]:
    """The figure and ``n`` axes: new ones (rows of at most 4) or those passed as ``ax``."""
    if ax is None:
        ncols = min(n, _MAX_COLUMNS)
        nrows = math.ceil(n / ncols)
        fig, axs = plt.subplots(
            nrows,
            ncols,
            figsize=(4.8 * ncols, 4.2 * nrows),
            layout="constrained",
            squeeze=False,
        )
        axes_list = list(axs.ravel())
        for unused in axes_list[n:]:
            fig.delaxes(unused)
        return fig, axes_list[:n]
    axes_list = [ax] if isinstance(ax, Axes) else list(ax)
    if len(axes_list) != n or not all(isinstance(a, Axes) for a in axes_list):
        raise ValueError(f"ax must provide {n} Axes (one per oscillator)")
    return axes_list[0].get_figure(), axes_list


def plot_phase_portrait(
    traj: xr.Dataset,
    oscillator: Any = None,
    *,
    ax: Axes | Sequence[Axes] | None = None,
    t_min: float | None = None,
    highlight_stick: bool = True,
    show_belt: bool = True,
    legend: bool = True,
) -> PlotResult:
    """Phase portraits ``x_i`` vs ``x_i'``, one panel per oscillator (paper Figures 7-13).

    Parameters
    ----------
    traj : xarray.Dataset
        Output of ``simulate`` for one parameter point: ``position`` and ``velocity``
        (oscillator, time), optionally ``stuck`` (oscillator, time) and the coordinate
        ``v0``.  Batch dimensions of size > 1 must be selected away first
        (``traj.sel(v0=1.0, T01=30.0)``), otherwise a ``ValueError`` is raised.
    oscillator : int or sequence of int, optional
        A value of the ``oscillator`` coordinate (one panel) or a list of them (one
        panel each, in that order).  By default all oscillators when there are at most
        4, otherwise the first 4 (with a ``UserWarning``).
    ax : Axes or sequence of Axes, optional
        Where to draw: one Axes per oscillator drawn.  By default a new figure with the
        panels side by side (rows of at most 4).
    t_min : float, optional
        Draw only samples with ``time >= t_min``.  Defaults to ``t_transient`` (coordinate
        or attribute of ``traj``) when present, so that the transient is discarded as in
        the paper (first half of the 120 s record); pass ``-numpy.inf`` to draw all.
    highlight_stick : bool, default True
        Overlay the stuck samples (``stuck == 1``, where ``x_i' = v0``) as a thick
        orange line.
    show_belt : bool, default True
        Dashed horizontal line at the belt velocity ``v0``.
    legend : bool, default True
        Add a small legend to each panel.

    Returns
    -------
    PlotResult
        ``ax`` is one Axes when ``oscillator`` is a single value, otherwise an array with
        one Axes per oscillator; ``artists`` maps the oscillator number to
        ``{"trajectory", "stick", "belt", "legend"}`` (entries None when not drawn).  The
        ``stick`` line holds NaN between separate stick episodes.
    """
    what = "plot_phase_portrait"
    traj = _single_trajectory(traj, ["position", "velocity"], ["stuck"], what)
    oscs = resolve_oscillators(oscillator_values(traj), oscillator, arg="oscillator")
    single = is_label(oscillator)
    fig, axes_list = _panel_axes(ax, len(oscs))

    if t_min is None:
        t_min = _scalar(traj, "t_transient")
    v0 = _scalar(traj, "v0")
    v0_units = _units_suffix(traj, "v0")
    time = traj[TIME_DIM].values
    keep = np.ones(time.shape, dtype=bool) if t_min is None else time >= t_min
    params = param_text(traj, SECTION_PARAMS)

    artists: dict[Any, dict[str, Any]] = {}
    for a, osc in zip(axes_list, oscs, strict=True):
        pos = _osc_sel(traj["position"], osc).values[keep]
        vel = _osc_sel(traj["velocity"], osc).values[keep]
        (line,) = a.plot(pos, vel, color=TRAJ_COLOR, lw=0.7, label="trajectory", zorder=2)
        belt = None
        if show_belt and v0 is not None:
            belt = a.axhline(
                v0,
                color=BELT_COLOR,
                ls="--",
                lw=0.9,
                zorder=1,
                label=f"belt velocity v0 = {fmt_value(v0)}{v0_units}",
            )
        stick = None
        if highlight_stick and "stuck" in traj.data_vars:
            stuck = np.asarray(_osc_sel(traj["stuck"], osc).values[keep]) != 0
            (stick,) = a.plot(
                np.where(stuck, pos, np.nan),
                np.where(stuck, vel, np.nan),
                color=STICK_COLOR,
                lw=3.0,
                marker="o",
                markersize=2.5,
                solid_capstyle="round",
                label=f"stick (x{osc}' = v0)",
                zorder=3,
            )
        a.set_xlabel(axis_label(traj["position"], f"x{osc}"))
        a.set_ylabel(axis_label(traj["velocity"], f"x{osc}'"))
        a.set_title(f"oscillator {osc}" + (f"\n{params}" if params else ""), fontsize="medium")
        leg = a.legend(loc="best", fontsize="x-small") if legend else None
        artists[osc] = {"trajectory": line, "stick": stick, "belt": belt, "legend": leg}

    ax_out: Any = axes_list[0] if single else np.array(axes_list, dtype=object)
    return PlotResult(fig, ax_out, artists)


def plot_time_series(
    traj: xr.Dataset,
    *,
    variable: str = "position",
    ax: Axes | None = None,
    oscillator: Any = None,
    show_transient: bool = True,
    show_belt: bool = True,
) -> PlotResult:
    """Time history of ``variable``, one line per oscillator (one trajectory of ``simulate``).

    Parameters
    ----------
    traj : xarray.Dataset
        Output of ``simulate`` for one parameter point (see :func:`plot_phase_portrait`).
    variable : str, default ``"position"``
        Variable with dims ``(oscillator, time)`` to draw (``position``, ``velocity``,
        ``stuck``, ...).  A flag variable (CF ``flag_values``, e.g. ``stuck``) is drawn
        as steps with its values named by ``flag_meanings`` on the y axis.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into.
    oscillator : int or sequence of int, optional
        The oscillator(s) to draw (default: all when there are at most 4, else the first
        4).  Each oscillator keeps its style whatever the selection: 1 navy solid,
        2 orange dashed, then further hues and dash patterns.
    show_transient : bool, default True
        Shade ``time < t_transient`` when ``t_transient`` is known.
    show_belt : bool, default True
        For ``variable="velocity"``, dashed line at the belt velocity ``v0``.

    Returns
    -------
    PlotResult
        ``artists`` maps the oscillator number to its Line2D, plus ``"transient"``,
        ``"belt"`` and ``"legend"`` (None when not drawn).
    """
    what = "plot_time_series"
    traj = _single_trajectory(traj, [variable], [], what)
    oscs = resolve_oscillators(oscillator_values(traj), oscillator, arg="oscillator")
    fig, ax = new_axes(ax, (8.0, 3.6))
    time = traj[TIME_DIM].values
    da = traj[variable]
    is_flag = "flag_values" in da.attrs
    artists: dict[Any, Any] = {}
    for osc in oscs:
        (line,) = ax.plot(
            time,
            _osc_sel(da, osc).values,
            lw=0.9,
            label=f"oscillator {osc}",
            drawstyle="steps-post" if is_flag else "default",
            **osc_style(osc),
        )
        artists[osc] = line
    t_tr = _scalar(traj, "t_transient")
    artists["transient"] = None
    if show_transient and t_tr is not None and time.size:
        artists["transient"] = ax.axvspan(
            float(time[0]), t_tr, color="0.9", zorder=0, label="transient (discarded)"
        )
    v0 = _scalar(traj, "v0")
    v0_units = _units_suffix(traj, "v0")
    artists["belt"] = None
    if show_belt and variable == "velocity" and v0 is not None:
        artists["belt"] = ax.axhline(
            v0,
            color=BELT_COLOR,
            ls=":",
            lw=1.0,
            label=f"belt velocity v0 = {fmt_value(v0)}{v0_units}",
        )
    ax.set_xlabel(axis_label(traj[TIME_DIM], "t"))
    ax.set_ylabel(axis_label(da, str(variable)))
    if is_flag:  # a flag (``stuck``): its values named by the CF flag meanings
        values, meanings = flag_info(da, 2)
        ax.set_yticks(values.astype(float), meanings)
    if time.size:
        ax.set_xlim(float(time[0]), float(time[-1]))
    params = param_text(traj, SECTION_PARAMS)
    if params:
        ax.set_title(params, fontsize="medium")
    artists["legend"] = ax.legend(
        loc="upper left",
        bbox_to_anchor=(1.01, 1.0),
        borderaxespad=0.0,
        fontsize="small",
        frameon=False,
    )
    return PlotResult(fig, ax, artists)
