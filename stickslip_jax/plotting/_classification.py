"""Multi-oscillator summaries: the chaos congruence map and the classification figure."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.axes import Axes

from ._common import (
    CIVIDIS,
    FAILED_COLOR,
    PlotResult,
    new_axes,
    ordered_colors,
    oscillator_values,
    pale,
    require_vars,
    resolve_oscillators,
    select_oscillators,
    with_oscillator_coord,
)
from ._grid import (
    Categories,
    categorical_mesh,
    failed_mask,
    is_one_dimensional,
    map_title,
    prepare_grid,
)
from ._maps import chaos_panel, stick_panel

#: Width (inches) of the legend column of :func:`plot_classification`.
_LEGEND_WIDTH = 0.42 * 13.0 / 2.42


def _count_label(k: int, m: int) -> str:
    if k == 0:
        return "none chaotic"
    if k == m:
        return f"all {m} chaotic" if m > 1 else "chaotic"
    return f"{k} of {m} chaotic"


def _selection_note(shown: list[Any], available: list[Any]) -> str | None:
    """``"oscillators 1-4 of 5"`` when ``shown`` leaves some of ``available`` out."""
    if len(shown) == len(available):
        return None
    idx = [available.index(o) for o in shown]
    if len(shown) > 2 and idx == list(range(idx[0], idx[0] + len(idx))):
        which = f"{shown[0]}-{shown[-1]}"
    else:
        which = ", ".join(map(str, shown))
    word = "oscillator" if len(shown) == 1 else "oscillators"
    return f"{word} {which} of {len(available)} (pass oscillators=[...] for others)"


def plot_chaos_congruence(
    ds: xr.Dataset,
    oscillators: Any = None,
    *,
    x: Hashable | None = None,
    y: Hashable | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Overlay of the chaos domains of several oscillators (compare Figures 3a/3b, 4a/4b).

    The paper notes the chaotic domains of its two oscillators are "almost congruent";
    this map shows where they are not.  For exactly two oscillators each cell tells which
    of them is chaotic; for any other number it shows *how many* are chaotic.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` (``chaotic`` with an ``oscillator`` dimension,
        ``status``) over a two-parameter section.
    oscillators : sequence of int, optional
        Oscillators to compare (default: all of them, however many).
    x, y, ax, title, legend, legend_counts
        As in :func:`plot_chaos_map`.

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` holds the codes of ``artists["categories"]``.  Two
        oscillators ``a, b``: 0 neither, 1 only ``a``, 2 only ``b``, 3 both chaotic,
        4 failed.  ``m`` oscillators otherwise: ``k`` = number of chaotic oscillators
        (0..m), ``m + 1`` failed.  A cell missing for any oscillator is left blank.
    """
    require_vars(ds, ["chaotic"], "plot_chaos_congruence")
    ds = with_oscillator_coord(ds)
    available = oscillator_values(ds)
    oscs = resolve_oscillators(available, oscillators, arg="oscillators", default_max=None)
    variables = {f"chaotic{i}": select_oscillators(ds, "chaotic", o) for i, o in enumerate(oscs)}
    grid, x, y, extra = prepare_grid(
        ds,
        variables,
        x,
        y,
        name="chaotic",
        hint="plot_chaos_strips (one strip per oscillator)",
    )
    vals = np.stack([grid[name].values.astype(float) for name in variables])
    chaotic = vals != 0
    m = len(oscs)
    if m == 2:
        codes = chaotic[0] + 2.0 * chaotic[1]
        # pale / orange / blue / navy: distinct hues *and* decreasing lightness (grey-safe)
        colors = [pale(CIVIDIS(0.9), 0.6), "#e69f00", "#0072b2", CIVIDIS(0.0)]
        labels = [
            "neither chaotic",
            f"only oscillator {oscs[0]}",
            f"only oscillator {oscs[1]}",
            "both chaotic",
        ]
        kind = "chaos congruence"
    else:
        codes = chaotic.sum(axis=0).astype(float)
        colors = ordered_colors(m, 0.9)
        labels = [_count_label(k, m) for k in range(m + 1)]
        kind = f"number of chaotic oscillators (of {m})"
    if oscs != available:
        kind += f", oscillators {', '.join(map(str, oscs))}"
    failed_code = len(colors)
    codes[np.isnan(vals).any(axis=0)] = np.nan
    codes[failed_mask(grid, codes.shape)] = failed_code
    fig, ax = new_axes(ax, (6.6, 4.2))
    artists = categorical_mesh(
        ax,
        grid,
        x,
        y,
        Categories(codes, [*colors, FAILED_COLOR], [*labels, "failed (status != 0)"], failed_code),
        legend=legend,
        legend_counts=legend_counts,
    )
    ax.set_title(
        map_title(kind, None, grid, x, y, extra) if title is None else title, fontsize="medium"
    )
    artists["oscillators"] = oscs
    return PlotResult(fig, ax, artists)


def plot_classification(
    ds: xr.Dataset,
    *,
    x: Hashable | None = None,
    y: Hashable | None = None,
    oscillators: Any = None,
    show_brief: bool | None = None,
    figsize: tuple[float, float] | None = None,
) -> PlotResult:
    """Summary figure: chaos domains (top row) and stick classes (bottom row).

    On a two-parameter section there is one column per oscillator, each with its chaos
    map (Figures 3/4) above its stick-class map (Figures 5/6); for the paper's two
    oscillators this is the 2x2 figure of panels (a) and (b).  On a one-parameter sweep
    (``y=None`` and a single swept dimension of size > 1, e.g. one mass over ``v0``) the
    figure has two panels of strips instead, one strip per oscillator (see
    :func:`plot_chaos_strips`).  A Dataset computed without the twin test (no
    ``chaotic``) gets only the stick-class row; one without ``stick_class`` only the chaos
    row.  The legend of each row is drawn once, in a narrow last column.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` over one section (or one 1-D sweep).
    x, y
        Swept dimensions on the axes (see :func:`plot_chaos_map`); with ``y=None`` and
        no other swept dimension of size > 1 the strips are drawn.
    oscillators : int or sequence of int, optional
        Oscillators to show, in this order.  Default: all when there are at most 4,
        otherwise only the **first 4**, with a ``UserWarning`` (pass e.g.
        ``oscillators=[1, 10, 20]`` or ``oscillators=list(ds.oscillator.values)`` for
        others).  Whenever fewer oscillators are shown than the Dataset has, the
        figure's title says which (``"oscillators 1-4 of 5 ..."``).
    show_brief : bool, optional
        Crosses of condition (5) on the stick-class panels; by default drawn when
        ``brief_stick`` is present.
    figsize : (float, float), optional
        Figure size in inches (default 13 x 8.5 for two oscillators, scaled with the
        number of columns, rows and strips).  The function builds its own figure (it
        takes no ``ax``); draw single panels into axes of your own with
        :func:`plot_chaos_map`, :func:`plot_stick_class_map` or the strip functions.

    Returns
    -------
    PlotResult
        ``ax`` is the 2-D array of data axes, rows ``(chaos, stick)`` (those drawn) by
        columns (one per oscillator; a single column of strips for a 1-D sweep).
        ``artists`` maps ``"chaos<k>"`` and ``"stick<k>"`` (oscillator ``k``) to the
        artists dicts of the map panels -- or ``"chaos"`` and ``"stick"`` to those of the
        strip panels --, ``"chaos_legend"`` / ``"stick_legend"`` to the shared legends
        and ``"oscillators"`` to the oscillators shown; ``"note"`` is the figure title
        naming them when some are left out (else None).
    """
    panels = (("chaos", "chaotic"), ("stick", "stick_class"))
    kinds = [kind for kind, var in panels if var in ds.data_vars]
    if not kinds:
        require_vars(ds, ["chaotic", "stick_class"], "plot_classification")
    ds = with_oscillator_coord(ds)
    available = oscillator_values(ds)
    oscs = resolve_oscillators(available, oscillators, arg="oscillators")
    if show_brief is None:
        show_brief = "brief_stick" in ds.data_vars
    elif show_brief:
        require_vars(ds, ["brief_stick"], "plot_classification(show_brief=True)")
    ref = ds["stick_class" if "stick" in kinds else "chaotic"]
    strips = is_one_dimensional(ref, x, y)
    columns = [oscs] if strips else [[o] for o in oscs]
    if strips:
        panel_w, row_h = 7.2, 1.5 + 0.45 * len(oscs)
    else:
        panel_w, row_h = (13.0 / 2.42 if len(columns) <= 2 else 4.3), 4.25
    fig, grid_axes = plt.subplots(
        len(kinds),
        len(columns) + 1,
        figsize=figsize or (panel_w * len(columns) + _LEGEND_WIDTH, row_h * len(kinds)),
        layout="constrained",
        squeeze=False,
        width_ratios=[1.0] * len(columns) + [_LEGEND_WIDTH / panel_w],
    )
    axes = grid_axes[:, :-1]
    note = _selection_note(oscs, available)
    artists: dict[str, Any] = {
        "oscillators": oscs,
        "note": None if note is None else fig.suptitle(note, fontsize="medium"),
    }
    for row, kind in enumerate(kinds):
        first = None
        for col, col_oscs in enumerate(columns):
            kwargs = {"show_brief": show_brief} if kind == "stick" else {}
            res = (chaos_panel if kind == "chaos" else stick_panel)(
                ds,
                col_oscs,
                x=x,
                y=y,
                ax=axes[row, col],
                strips=strips,
                legend=False,
                legend_counts=False,
                **kwargs,
            )
            artists[kind if strips else f"{kind}{col_oscs[0]}"] = res.artists
            first = first or res.artists
        # one shared legend per row, in its own column so that all panels have equal size
        lax = grid_axes[row, -1]
        lax.set_axis_off()
        artists[f"{kind}_legend"] = lax.legend(
            handles=first["legend_handles"],  # same categories in every panel of the row
            loc="center left",
            borderaxespad=0.0,
            fontsize="small",
            frameon=False,
        )
    return PlotResult(fig, axes, artists)
