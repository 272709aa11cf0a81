"""Plotting of classification maps and trajectories (matplotlib only).

This module reproduces the figures of Awrejcewicz, Dzyubak & Grebogi (2005),
"Estimation of chaotic and regular (stick-slip and slip-slip) oscillations exhibited by
coupled oscillators with dry friction":

* Figures 3-4 -- domains of chaotic vibration of each oscillator over a two-parameter
  section, :func:`plot_chaos_map` (and :func:`plot_chaos_congruence` to compare the two
  oscillators directly);
* Figures 5-6 -- domains of stick-slip / slip-slip motion classified by the maximum stick
  ("adhesion") time, with crosses where condition (5) holds although
  ``max dt_st < 0.5``, :func:`plot_stick_class_map`;
* all four panels at once, :func:`plot_classification`;
* Figures 7-13 -- phase portraits ``x_i`` vs ``x_i'`` with the stick segments highlighted,
  :func:`plot_phase_portrait`, and plain time histories, :func:`plot_time_series`.

The functions only take :class:`xarray.Dataset` objects (the outputs of ``classify_grid``
and ``simulate``) and depend on numpy, xarray and matplotlib; they never import jax.
Every function accepts an existing ``ax`` (or ``axes``) and otherwise creates a new figure
with :func:`matplotlib.pyplot.subplots`; it returns a :class:`PlotResult` ``(fig, ax,
artists)`` so that callers (and tests) can inspect what was drawn.

Colour choices: categorical maps use discrete samples of *cividis* (monotone lightness,
readable in grey scale and by colour-blind readers; the congruence map adds the
Okabe-Ito orange and blue, still ordered in lightness); cells whose integration failed
(``status != 0``) are drawn light grey with a dense cross hatch and are never counted as
regular, chaotic or in any stick class.  Cells without data (NaN) are left blank.
Phase portraits draw the orbit thin and dark and the stick segments thick and orange.
"""

from __future__ import annotations

import re
from collections.abc import Hashable, Sequence
from typing import Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection, QuadMesh
from matplotlib.colors import BoundaryNorm, ListedColormap, to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

__all__ = [
    "PlotResult",
    "plot_chaos_congruence",
    "plot_chaos_map",
    "plot_classification",
    "plot_phase_portrait",
    "plot_stick_class_map",
    "plot_time_series",
]

OSC_DIM = "oscillator"
TIME_DIM = "time"

#: Parameters whose fixed value is quoted in titles ("section T02 = 19.62 N").
_SECTION_PARAMS: tuple[str, ...] = ("v0", "T01", "T02")

_CIVIDIS = plt.colormaps["cividis"]


def _pale(color: Any, white: float) -> tuple[float, float, float, float]:
    """``color`` mixed with a fraction ``white`` of white (keeps the lightness order)."""
    r, g, b, a = to_rgba(color)
    return (r + (1 - r) * white, g + (1 - g) * white, b + (1 - b) * white, a)


#: Failed / non-ok integration cells: light grey with a dark dense hatch.
FAILED_COLOR = "#d0d0d0"
FAILED_HATCH = "xxxx"
FAILED_HATCH_COLOR = "#303030"
#: Trajectory colours (dark navy / Okabe-Ito orange, distinct in lightness and hue).
_TRAJ_COLOR = "#1b2f5b"
_STICK_COLOR = "#e69f00"
_BELT_COLOR = "0.35"
_OSC_STYLES = {1: dict(color=_TRAJ_COLOR, ls="-"), 2: dict(color="#c26a00", ls="--")}


class PlotResult(NamedTuple):
    """What a plotting function drew.

    Attributes
    ----------
    fig : matplotlib.figure.Figure
        The figure holding the axes.
    ax : matplotlib.axes.Axes or numpy.ndarray of Axes
        The axes drawn into (an array for multi-panel plots).
    artists : dict
        The artists that carry the data, keyed by role (``"mesh"``, ``"failed"``,
        ``"crosses"``, ``"legend"``, ``"trajectory"``, ``"stick"``, ``"belt"``, ...), plus
        ``"categories"`` for categorical maps: a list of ``(code, label, rgba)`` giving
        the meaning of the integer values stored in the mesh array.
    """

    fig: Figure
    ax: Any
    artists: dict[str, Any]


# ---------------------------------------------------------------------------------------
# generic helpers
# ---------------------------------------------------------------------------------------


def _fmt_value(value: Any) -> str:
    try:
        return f"{float(value):.6g}"
    except (TypeError, ValueError):
        return str(value)


def _axis_label(obj: xr.DataArray, symbol: str) -> str:
    """``"<long_name> <symbol> [<units>]"``, e.g. ``"belt velocity v0 [m s-1]"``."""
    long_name = obj.attrs.get("long_name")
    parts = [str(long_name)] if long_name and str(long_name) != symbol else []
    parts.append(symbol)
    label = " ".join(parts)
    units = obj.attrs.get("units")
    if units not in (None, ""):
        label += f" [{units}]"
    return label


def _param_text(obj: xr.Dataset, names: Sequence[Hashable]) -> str:
    """``"T02 = 19.62 N, ..."`` for those ``names`` that are scalar coordinates of ``obj``."""
    parts = []
    for name in names:
        if name in obj.coords and obj.coords[name].ndim == 0:
            coord = obj.coords[name]
            units = coord.attrs.get("units", "")
            parts.append(f"{name} = {_fmt_value(coord.values)}{' ' + units if units else ''}")
    return ", ".join(parts)


def _new_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
        return fig, ax
    if not isinstance(ax, Axes):
        raise TypeError(f"ax must be a matplotlib Axes, got {type(ax).__name__}")
    return ax.get_figure(), ax


def _require_vars(ds: xr.Dataset, names: Sequence[str], what: str) -> None:
    missing = [n for n in names if n not in ds.data_vars]
    if missing:
        raise ValueError(
            f"{what} needs variable(s) {missing} in the Dataset; it has {sorted(map(str, ds))}"
        )


def _flag_info(da: xr.DataArray, default_n: int) -> tuple[np.ndarray, list[str]]:
    values = np.asarray(da.attrs.get("flag_values", np.arange(default_n)), dtype=int).ravel()
    meanings = str(da.attrs.get("flag_meanings", "")).split()
    if len(meanings) != values.size:
        meanings = [f"class {v}" for v in values]
    return values, meanings


def _select_oscillator(ds: xr.Dataset, var: str, oscillator: int) -> xr.DataArray:
    da = ds[var]
    if OSC_DIM not in da.dims:
        raise ValueError(f"variable {var!r} has no {OSC_DIM!r} dimension (dims: {da.dims})")
    available = np.asarray(ds[OSC_DIM].values).tolist()
    if oscillator not in available:
        raise ValueError(f"oscillator={oscillator!r} not available; choose from {available}")
    return da.sel({OSC_DIM: oscillator}, drop=True)


# ---------------------------------------------------------------------------------------
# 2-D grid helpers (classification maps)
# ---------------------------------------------------------------------------------------


def _cell_edges(values: np.ndarray, name: Hashable) -> np.ndarray:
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


def _grid_2d(
    sub: xr.Dataset, ref: str, x: Hashable, y: Hashable | None
) -> tuple[xr.Dataset, Hashable, Hashable, list[Hashable]]:
    """Reduce ``sub`` to the 2-D grid ``(y, x)`` of its variable ``ref``.

    Swept dimensions other than ``x`` and ``y`` must have size 1 (they are squeezed and
    quoted in the title); otherwise a ``ValueError`` names them.  The result is sorted
    along both coordinates and transposed to ``(y, x)``.
    """
    dims = [d for d in sub[ref].dims if d != OSC_DIM]
    if x not in dims:
        hint = " (it is a scalar coordinate: it was selected away)" if x in sub.coords else ""
        raise ValueError(
            f"x={x!r} is not a swept dimension of {ref!r}{hint}; swept dimensions: {dims}"
        )
    others = [d for d in dims if d != x]
    if y is None:
        big = [d for d in others if sub.sizes[d] > 1]
        if len(big) == 1:
            y = big[0]
        elif not big and len(others) == 1:
            y = others[0]
        elif not others:
            raise ValueError(
                f"cannot infer y: {ref!r} has only one swept dimension ({x!r}); a map needs 2"
            )
        else:
            raise ValueError(
                f"cannot infer y: several swept dimensions remain besides x={x!r}: "
                f"{big or others}; pass y=... and select the others with .sel(...)"
            )
    elif y == x:
        raise ValueError(f"x and y must differ (both are {x!r})")
    elif y not in dims:
        hint = " (it is a scalar coordinate: it was selected away)" if y in sub.coords else ""
        raise ValueError(
            f"y={y!r} is not a swept dimension of {ref!r}{hint}; swept dimensions: {dims}"
        )
    extra = [d for d in dims if d not in (x, y)]
    too_big = {d: sub.sizes[d] for d in extra if sub.sizes[d] > 1}
    if too_big:
        sel = ", ".join(f"{d}=..." for d in too_big)
        raise ValueError(
            f"extra swept dimension(s) {list(too_big)} (sizes {list(too_big.values())}) besides "
            f"x={x!r}, y={y!r}; select a section first, e.g. ds.sel({sel})"
        )
    sub = sub.isel({d: 0 for d in extra})
    for name in (x, y):
        if not np.issubdtype(np.asarray(sub[name].values).dtype, np.number):
            raise ValueError(f"coordinate {name!r} must be numeric to draw cells")
    sub = sub.sortby([x, y]).transpose(y, x, ...)
    return sub, x, y, extra


def _failed_mask(grid: xr.Dataset, shape: tuple[int, ...]) -> np.ndarray:
    """Cells whose integration failed (``status != 0``); none when ``status`` is absent."""
    if "status" not in grid:
        return np.zeros(shape, dtype=bool)
    status = grid["status"].values.astype(float)
    return (status != 0) & ~np.isnan(status)


def _prepare_grid(
    ds: xr.Dataset,
    variables: dict[str, xr.DataArray],
    x: Hashable,
    y: Hashable | None,
) -> tuple[xr.Dataset, Hashable, Hashable, list[Hashable]]:
    """Collect ``variables`` (first one is the reference) and ``status`` on the (y, x) grid."""
    ref = next(iter(variables))
    sub = xr.Dataset(variables)
    if "status" in ds.data_vars:
        sub["status"] = ds["status"].broadcast_like(variables[ref])
    return _grid_2d(sub, ref, x, y)


def _categorical_mesh(
    ax: Axes,
    grid: xr.Dataset,
    x: Hashable,
    y: Hashable,
    codes: np.ndarray,
    colors: Sequence[Any],
    labels: Sequence[str],
    *,
    failed_code: int,
    failed: np.ndarray,
    legend: bool,
    legend_counts: bool = True,
    legend_extra: Sequence[tuple[Any, str]] = (),
) -> dict[str, Any]:
    """Draw integer ``codes`` (``(ny, nx)``, NaN = no data) as a categorical QuadMesh."""
    xe = _cell_edges(grid[x].values, x)
    ye = _cell_edges(grid[y].values, y)
    n = len(colors)
    cmap = ListedColormap(list(colors), name="categories").with_extremes(bad=(1.0, 1.0, 1.0, 0.0))
    norm = BoundaryNorm(np.arange(n + 1) - 0.5, n)
    data = np.ma.masked_invalid(codes.astype(float))
    mesh: QuadMesh = ax.pcolormesh(
        xe, ye, data, cmap=cmap, norm=norm, shading="flat", edgecolors="none"
    )
    ax.set_xlim(xe[0], xe[-1])
    ax.set_ylim(ye[0], ye[-1])
    ax.set_xlabel(_axis_label(grid[x], str(x)))
    ax.set_ylabel(_axis_label(grid[y], str(y)))

    failed_coll = None
    if failed.any():
        jj, ii = np.nonzero(failed)
        verts = [
            [(xe[i], ye[j]), (xe[i + 1], ye[j]), (xe[i + 1], ye[j + 1]), (xe[i], ye[j + 1])]
            for j, i in zip(jj, ii, strict=True)
        ]
        failed_coll = PolyCollection(
            verts,
            facecolors="none",
            edgecolors=FAILED_HATCH_COLOR,
            linewidths=0.0,
            hatch=FAILED_HATCH,
            zorder=mesh.get_zorder() + 0.1,
        )
        ax.add_collection(failed_coll, autolim=False)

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
    for handle, label in legend_extra:
        handle.set_label(label)
        handles.append(handle)
    leg = None
    if legend:
        leg = ax.legend(
            handles=handles,
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            borderaxespad=0.0,
            fontsize="small",
            title="cells (count)" if legend_counts else None,
            title_fontsize="small",
            frameon=False,
        )
    return {
        "mesh": mesh,
        "failed": failed_coll,
        "legend": leg,
        "legend_handles": handles,
        "categories": categories,
    }


def _map_title(
    kind: str,
    oscillator: int | None,
    grid: xr.Dataset,
    x: Hashable,
    y: Hashable,
    extra: Sequence[Hashable],
) -> str:
    """Title with the fixed section parameters (paper: "in the section T02 = 19.62")."""
    head = f"oscillator {oscillator}: {kind}" if oscillator is not None else kind
    names = [p for p in _SECTION_PARAMS if p not in (x, y)]
    section = _param_text(grid, names + [d for d in extra if d not in names])
    return f"{head}\n{section}" if section else head


# ---------------------------------------------------------------------------------------
# classification maps (Figures 3-6)
# ---------------------------------------------------------------------------------------


def plot_chaos_map(
    ds: xr.Dataset,
    oscillator: int = 1,
    *,
    x: Hashable = "v0",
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
        oscillator) and ``status`` (swept dims...).
    oscillator : int, default 1
        Which oscillator (1 -> panel (a), 2 -> panel (b) of Figures 3-4).
    x : hashable, default ``"v0"``
        Swept dimension on the horizontal axis.
    y : hashable, optional
        Swept dimension on the vertical axis.  Inferred when exactly one other swept
        dimension of size > 1 remains (e.g. ``T01`` for Figure 3, ``T02`` for Figure 4).
        Further swept dimensions must be of size 1 (select a section with ``.sel``).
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
        ``artists["failed"]`` the hatched overlay of failed cells (or None).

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
    _require_vars(ds, ["chaotic"], "plot_chaos_map")
    chaotic = _select_oscillator(ds, "chaotic", oscillator)
    grid, x, y, extra = _prepare_grid(ds, {"chaotic": chaotic}, x, y)
    vals = grid["chaotic"].values.astype(float)
    codes = np.where(vals != 0, 1.0, 0.0)
    codes[np.isnan(vals)] = np.nan
    failed = _failed_mask(grid, codes.shape)
    codes[failed] = 2
    colors = [_pale(_CIVIDIS(0.9), 0.6), _CIVIDIS(0.0), FAILED_COLOR]
    labels = ["regular", "chaotic", "failed (status != 0)"]
    fig, ax = _new_axes(ax, (6.4, 4.2))
    artists = _categorical_mesh(
        ax,
        grid,
        x,
        y,
        codes,
        colors,
        labels,
        failed_code=2,
        failed=failed,
        legend=legend,
        legend_counts=legend_counts,
    )
    ax.set_title(
        _map_title("chaos domains", oscillator, grid, x, y, extra) if title is None else title,
        fontsize="medium",
    )
    return PlotResult(fig, ax, artists)


def plot_chaos_congruence(
    ds: xr.Dataset,
    *,
    x: Hashable = "v0",
    y: Hashable | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Overlay of the chaos domains of both oscillators (comparison of Figures 3a/3b, 4a/4b).

    The paper notes the chaotic domains of the two oscillators are "almost congruent";
    this map shows where they are not.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` (``chaotic`` for oscillators 1 and 2, ``status``).
    x, y, ax, title, legend, legend_counts
        As in :func:`plot_chaos_map`.

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` holds codes 0 neither, 1 only oscillator 1, 2 only
        oscillator 2, 3 both chaotic, 4 failed (see ``artists["categories"]``).
    """
    _require_vars(ds, ["chaotic"], "plot_chaos_congruence")
    c1 = _select_oscillator(ds, "chaotic", 1)
    c2 = _select_oscillator(ds, "chaotic", 2)
    grid, x, y, extra = _prepare_grid(ds, {"chaotic1": c1, "chaotic2": c2}, x, y)
    v1 = grid["chaotic1"].values.astype(float)
    v2 = grid["chaotic2"].values.astype(float)
    codes = (v1 != 0).astype(float) + 2.0 * (v2 != 0)
    codes = np.choose(codes.astype(int), [0.0, 1.0, 2.0, 3.0])
    codes[np.isnan(v1) | np.isnan(v2)] = np.nan
    failed = _failed_mask(grid, codes.shape)
    codes[failed] = 4
    # pale / orange / blue / navy: distinct hues *and* decreasing lightness (grey-safe)
    colors = [_pale(_CIVIDIS(0.9), 0.6), "#e69f00", "#0072b2", _CIVIDIS(0.0), FAILED_COLOR]
    labels = [
        "neither chaotic",
        "only oscillator 1",
        "only oscillator 2",
        "both chaotic",
        "failed (status != 0)",
    ]
    fig, ax = _new_axes(ax, (6.6, 4.2))
    artists = _categorical_mesh(
        ax,
        grid,
        x,
        y,
        codes,
        colors,
        labels,
        failed_code=4,
        failed=failed,
        legend=legend,
        legend_counts=legend_counts,
    )
    ax.set_title(
        _map_title("chaos congruence", None, grid, x, y, extra) if title is None else title,
        fontsize="medium",
    )
    return PlotResult(fig, ax, artists)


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


def plot_stick_class_map(
    ds: xr.Dataset,
    oscillator: int = 1,
    *,
    x: Hashable = "v0",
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
    oscillator : int, default 1
        Which oscillator (panel (a) or (b) of Figures 5-6).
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
    _require_vars(ds, ["stick_class"], "plot_stick_class_map")
    if show_brief:
        _require_vars(ds, ["brief_stick"], "plot_stick_class_map(show_brief=True)")
    variables = {"stick_class": _select_oscillator(ds, "stick_class", oscillator)}
    if show_brief:
        variables["brief_stick"] = _select_oscillator(ds, "brief_stick", oscillator)
    grid, x, y, extra = _prepare_grid(ds, variables, x, y)

    flag_values, meanings = _flag_info(ds["stick_class"], 5)
    n_cls = flag_values.size
    vals = grid["stick_class"].values.astype(float)
    codes = np.full(vals.shape, np.nan)
    for k, fv in enumerate(flag_values):
        codes[vals == fv] = k
    failed = _failed_mask(grid, codes.shape)
    failed_code = n_cls
    codes[failed] = failed_code
    colors = [_pale(_CIVIDIS(0.95), 0.6)]
    colors += [_CIVIDIS(v) for v in np.linspace(0.75, 0.0, n_cls - 1)]
    colors.append(FAILED_COLOR)
    labels = [_stick_label(m) for m in meanings] + ["failed (status != 0)"]

    fig, ax = _new_axes(ax, (7.0, 4.2))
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
    artists = _categorical_mesh(
        ax,
        grid,
        x,
        y,
        codes,
        colors,
        labels,
        failed_code=failed_code,
        failed=failed,
        legend=legend,
        legend_counts=legend_counts,
        legend_extra=legend_extra,
    )
    crosses = None
    if show_brief:
        jj, ii = np.nonzero(brief_cells)
        xs = grid[x].values[ii].astype(float)
        ys = grid[y].values[jj].astype(float)
        bbox = ax.get_window_extent()
        cell_pt = min(bbox.width / grid.sizes[x], bbox.height / grid.sizes[y]) * 72 / fig.dpi
        size = float(np.clip(0.7 * cell_pt, 2.0, 7.0)) ** 2
        crosses = ax.scatter(
            xs,
            ys,
            s=size,
            marker="x",
            c="black",
            linewidths=0.8,
            zorder=3,
            label="condition (5)",
        )
    artists["crosses"] = crosses
    ax.set_title(
        _map_title("stick classes", oscillator, grid, x, y, extra) if title is None else title,
        fontsize="medium",
    )
    return PlotResult(fig, ax, artists)


def plot_classification(
    ds: xr.Dataset,
    *,
    x: Hashable = "v0",
    y: Hashable | None = None,
    figsize: tuple[float, float] | None = None,
) -> PlotResult:
    """2x2 summary: chaos maps (top, Figures 3/4 a-b) and stick classes (bottom, 5/6 a-b).

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` over one two-parameter section.
    x, y
        Swept dimensions on the axes (see :func:`plot_chaos_map`).
    figsize : (float, float), optional
        Figure size in inches (default 13 x 8.5).

    Returns
    -------
    PlotResult
        ``ax`` is the 2x2 array of axes; ``artists`` maps ``"chaos1"``, ``"chaos2"``,
        ``"stick1"``, ``"stick2"`` to the artists dicts of the panels, and
        ``"chaos_legend"``, ``"stick_legend"`` to the two shared legends (drawn in a narrow
        third column).
    """
    fig, grid_axes = plt.subplots(
        2,
        3,
        figsize=figsize or (13.0, 8.5),
        layout="constrained",
        squeeze=False,
        width_ratios=[1.0, 1.0, 0.42],
    )
    axes = grid_axes[:, :2]
    artists: dict[str, Any] = {}
    for col, osc in enumerate((1, 2)):
        for row, (kind, func) in enumerate(
            (("chaos", plot_chaos_map), ("stick", plot_stick_class_map))
        ):
            res = func(ds, osc, x=x, y=y, ax=axes[row, col], legend=False, legend_counts=False)
            artists[f"{kind}{osc}"] = res.artists
    # one shared legend per row, in its own column so that all four panels have equal size
    for row, kind in enumerate(("chaos", "stick")):
        lax = grid_axes[row, 2]
        lax.set_axis_off()
        artists[f"{kind}_legend"] = lax.legend(
            handles=artists[f"{kind}1"]["legend_handles"],  # same categories in both panels
            loc="center left",
            borderaxespad=0.0,
            fontsize="small",
            frameon=False,
        )
    return PlotResult(fig, axes, artists)


# ---------------------------------------------------------------------------------------
# trajectories (Figures 7-13)
# ---------------------------------------------------------------------------------------


def _single_trajectory(
    traj: xr.Dataset, required: Sequence[str], optional: Sequence[str], what: str
) -> xr.Dataset:
    """Check dims ``(oscillator, time)``; squeeze size-1 batch dims, reject bigger ones."""
    _require_vars(traj, required, what)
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
    return traj.isel({d: 0 for d in extra})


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


def _osc_values(traj: xr.Dataset) -> list[int]:
    if OSC_DIM in traj.coords:
        return [int(v) for v in np.asarray(traj[OSC_DIM].values).ravel()]
    return [1, 2]


def _osc_sel(da: xr.DataArray, oscillator: int) -> xr.DataArray:
    if OSC_DIM not in da.dims:
        return da
    return da.sel({OSC_DIM: oscillator})


def plot_phase_portrait(
    traj: xr.Dataset,
    oscillator: int | None = None,
    *,
    ax: Axes | Sequence[Axes] | None = None,
    t_min: float | None = None,
    highlight_stick: bool = True,
    show_belt: bool = True,
    legend: bool = True,
) -> PlotResult:
    """Phase portrait ``x_i`` vs ``x_i'`` (paper Figures 7-13).

    Parameters
    ----------
    traj : xarray.Dataset
        Output of ``simulate`` for one parameter point: ``position`` and ``velocity``
        (oscillator, time), optionally ``stuck`` (oscillator, time) and the coordinate
        ``v0``.  Batch dimensions of size > 1 must be selected away first
        (``traj.sel(v0=1.0, T01=30.0)``), otherwise a ``ValueError`` is raised.
    oscillator : int, optional
        Plot only this oscillator; by default both, in two side-by-side panels.
    ax : Axes or sequence of two Axes, optional
        Where to draw (two axes when ``oscillator`` is None).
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
        ``ax`` is one Axes (single oscillator) or an array of two; ``artists`` maps the
        oscillator number to ``{"trajectory", "stick", "belt", "legend"}`` (entries None
        when not drawn).  The ``stick`` line holds NaN between separate stick episodes.
    """
    what = "plot_phase_portrait"
    traj = _single_trajectory(traj, ["position", "velocity"], ["stuck"], what)
    available = _osc_values(traj)
    if oscillator is not None and oscillator not in available:
        raise ValueError(f"oscillator={oscillator!r} not available; choose from {available}")
    oscs = available if oscillator is None else [oscillator]

    if ax is None:
        fig, axs = plt.subplots(
            1, len(oscs), figsize=(4.8 * len(oscs), 4.2), layout="constrained", squeeze=False
        )
        axes_list = list(axs.ravel())
    else:
        axes_list = [ax] if isinstance(ax, Axes) else list(ax)
        if len(axes_list) != len(oscs) or not all(isinstance(a, Axes) for a in axes_list):
            raise ValueError(f"ax must provide {len(oscs)} Axes (one per oscillator)")
        fig = axes_list[0].get_figure()

    if t_min is None:
        t_min = _scalar(traj, "t_transient")
    v0 = _scalar(traj, "v0")
    v0_units = _units_suffix(traj, "v0")
    time = traj[TIME_DIM].values
    keep = np.ones(time.shape, dtype=bool) if t_min is None else time >= t_min
    params = _param_text(traj, _SECTION_PARAMS)

    artists: dict[int, dict[str, Any]] = {}
    for a, osc in zip(axes_list, oscs, strict=True):
        pos = _osc_sel(traj["position"], osc).values[keep]
        vel = _osc_sel(traj["velocity"], osc).values[keep]
        (line,) = a.plot(pos, vel, color=_TRAJ_COLOR, lw=0.7, label="trajectory", zorder=2)
        belt = None
        if show_belt and v0 is not None:
            belt = a.axhline(
                v0,
                color=_BELT_COLOR,
                ls="--",
                lw=0.9,
                zorder=1,
                label=f"belt velocity v0 = {_fmt_value(v0)}{v0_units}",
            )
        stick = None
        if highlight_stick and "stuck" in traj.data_vars:
            stuck = np.asarray(_osc_sel(traj["stuck"], osc).values[keep]) != 0
            (stick,) = a.plot(
                np.where(stuck, pos, np.nan),
                np.where(stuck, vel, np.nan),
                color=_STICK_COLOR,
                lw=3.0,
                marker="o",
                markersize=2.5,
                solid_capstyle="round",
                label=f"stick (x{osc}' = v0)",
                zorder=3,
            )
        a.set_xlabel(_axis_label(traj["position"], f"x{osc}"))
        a.set_ylabel(_axis_label(traj["velocity"], f"x{osc}'"))
        a.set_title(f"oscillator {osc}" + (f"\n{params}" if params else ""), fontsize="medium")
        leg = a.legend(loc="best", fontsize="x-small") if legend else None
        artists[osc] = {"trajectory": line, "stick": stick, "belt": belt, "legend": leg}

    ax_out: Any = axes_list[0] if oscillator is not None else np.array(axes_list)
    return PlotResult(fig, ax_out, artists)


def plot_time_series(
    traj: xr.Dataset,
    *,
    variable: str = "position",
    ax: Axes | None = None,
    oscillator: int | None = None,
    show_transient: bool = True,
    show_belt: bool = True,
) -> PlotResult:
    """Time history of ``variable`` for both oscillators (one trajectory of ``simulate``).

    Parameters
    ----------
    traj : xarray.Dataset
        Output of ``simulate`` for one parameter point (see :func:`plot_phase_portrait`).
    variable : str, default ``"position"``
        Variable with dims ``(oscillator, time)`` to draw (``position``, ``velocity``,
        ``stuck``, ...).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into.
    oscillator : int, optional
        Only this oscillator (default: both, solid and dashed).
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
    available = _osc_values(traj)
    if oscillator is not None and oscillator not in available:
        raise ValueError(f"oscillator={oscillator!r} not available; choose from {available}")
    oscs = available if oscillator is None else [oscillator]
    fig, ax = _new_axes(ax, (8.0, 3.6))
    time = traj[TIME_DIM].values
    da = traj[variable]
    is_flag = "flag_values" in da.attrs
    artists: dict[Any, Any] = {}
    for osc in oscs:
        style = _OSC_STYLES.get(osc, {})
        (line,) = ax.plot(
            time,
            _osc_sel(da, osc).values,
            lw=0.9,
            label=f"oscillator {osc}",
            drawstyle="steps-post" if is_flag else "default",
            **style,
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
            color=_BELT_COLOR,
            ls=":",
            lw=1.0,
            label=f"belt velocity v0 = {_fmt_value(v0)}{v0_units}",
        )
    ax.set_xlabel(_axis_label(traj[TIME_DIM], "t"))
    ax.set_ylabel(_axis_label(da, str(variable)))
    if time.size:
        ax.set_xlim(float(time[0]), float(time[-1]))
    params = _param_text(traj, _SECTION_PARAMS)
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
