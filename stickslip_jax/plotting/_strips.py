"""Strips of a one-parameter sweep: one coloured band per oscillator along ``x``.

A single mass (or a chain) swept over one parameter, e.g. ``v0``, has no second axis for
a map; these plots stack the oscillators instead, first on top, with the colours,
failed-cell hatching and condition-(5) crosses of the maps.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import xarray as xr
from matplotlib.axes import Axes

from ._common import (
    PlotResult,
    oscillator_values,
    require_vars,
    resolve_oscillators,
    with_oscillator_coord,
)
from ._maps import chaos_panel, require_stick, stick_panel


def plot_chaos_strips(
    ds: xr.Dataset,
    oscillators: Any = None,
    *,
    x: Hashable | None = None,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Chaos domains of a 1-D sweep: one coloured strip per oscillator along ``x``.

    Parameters
    ----------
    ds : xarray.Dataset
        Output of ``classify_grid`` over one swept parameter (other swept dimensions
        must have size 1), with ``chaotic`` and ``status``.
    oscillators : int or sequence of int, optional
        Oscillators to draw, one strip each, top to bottom in the given order (default:
        all when there are at most 4, else the first 4 and a ``UserWarning``).
    x : hashable, optional
        The swept dimension (default ``v0`` if swept, else the first swept dimension).
    ax, title, legend, legend_counts
        As in :func:`plot_chaos_map`; the default title omits the oscillator, which the
        tick labels ``"oscillator k"`` name (unless a single oscillator is drawn).

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` is a QuadMesh whose array has one row per oscillator
        (``artists["oscillators"]``, same order) holding the codes of
        ``artists["categories"]`` (0 regular, 1 chaotic, 2 failed).
    """
    require_vars(ds, ["chaotic"], "plot_chaos_strips")
    ds = with_oscillator_coord(ds)
    oscs = resolve_oscillators(oscillator_values(ds), oscillators, arg="oscillators")
    return chaos_panel(
        ds,
        oscs,
        x=x,
        y=None,
        ax=ax,
        strips=True,
        title=title,
        legend=legend,
        legend_counts=legend_counts,
    )


def plot_stick_class_strips(
    ds: xr.Dataset,
    oscillators: Any = None,
    *,
    x: Hashable | None = None,
    ax: Axes | None = None,
    show_brief: bool = True,
    title: str | None = None,
    legend: bool = True,
    legend_counts: bool = True,
) -> PlotResult:
    """Stick classes of a 1-D sweep: one coloured strip per oscillator along ``x``.

    The strips use the colours of :func:`plot_stick_class_map`, and crosses mark the
    cells where condition (5) holds (``artists["crosses"]``, offsets ``(x, row)`` with
    ``row`` the index of the oscillator in ``artists["oscillators"]``).

    Parameters
    ----------
    ds, oscillators, x, ax, title, legend, legend_counts
        As in :func:`plot_chaos_strips`.
    show_brief : bool, default True
        Draw the crosses of condition (5) (needs ``brief_stick``).

    Returns
    -------
    PlotResult
        ``artists["mesh"]`` has one row of class codes per oscillator (failed cells get
        code 5).
    """
    require_stick(ds, show_brief, "plot_stick_class_strips")
    ds = with_oscillator_coord(ds)
    oscs = resolve_oscillators(oscillator_values(ds), oscillators, arg="oscillators")
    return stick_panel(
        ds,
        oscs,
        x=x,
        y=None,
        ax=ax,
        strips=True,
        show_brief=show_brief,
        title=title,
        legend=legend,
        legend_counts=legend_counts,
    )
