"""Shared pieces of the plotting package: result type, styles and generic helpers.

Nothing here draws a figure; the helpers format labels, check Datasets and resolve the
``oscillator=`` / ``oscillators=`` arguments of the public functions.
"""

from __future__ import annotations

import textwrap
import warnings
from collections.abc import Hashable, Sequence
from numbers import Real
from typing import Any, NamedTuple

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

OSC_DIM = "oscillator"
TIME_DIM = "time"

#: How many oscillators are drawn when the caller does not choose (multi-panel plots).
MAX_DEFAULT_OSCILLATORS = 4

#: Axis labels longer than this many characters are wrapped onto several lines.
LABEL_WIDTH = 40

#: Parameters whose fixed value is quoted in titles ("section T02 = 19.62 N").
SECTION_PARAMS: tuple[str, ...] = ("v0", "T01", "T02")

CIVIDIS = plt.colormaps["cividis"]

#: Failed / non-ok integration cells: light grey with a dark dense hatch.
FAILED_COLOR = "#d0d0d0"
FAILED_HATCH = "xxxx"
FAILED_HATCH_COLOR = "#303030"
#: Trajectory colours (dark navy / Okabe-Ito orange, distinct in lightness and hue).
TRAJ_COLOR = "#1b2f5b"
STICK_COLOR = "#e69f00"
BELT_COLOR = "0.35"
#: Line styles of the oscillators in time histories, cycled by oscillator number
#: (oscillator 1 navy solid, 2 dark orange dashed, then Okabe-Ito hues).
_OSC_COLORS = (TRAJ_COLOR, "#c26a00", "#009e73", "#cc79a7", "#56b4e9", "#d55e00", "#0072b2")
_OSC_LINESTYLES = ("-", "--", "-.", ":")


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


def pale(color: Any, white: float) -> tuple[float, float, float, float]:
    """``color`` mixed with a fraction ``white`` of white (keeps the lightness order)."""
    r, g, b, a = to_rgba(color)
    return (r + (1 - r) * white, g + (1 - g) * white, b + (1 - b) * white, a)


def ordered_colors(n_dark: int, pale_at: float) -> list[Any]:
    """A pale first colour then ``n_dark`` cividis colours from light to dark.

    Used by ordinal categories (stick classes, number of chaotic oscillators): the
    lightness decreases monotonically, so the order survives grey-scale printing.
    """
    dark = np.linspace(0.75, 0.0, n_dark) if n_dark > 1 else np.zeros(n_dark)
    return [pale(CIVIDIS(pale_at), 0.6), *(CIVIDIS(v) for v in dark)]


def osc_style(oscillator: Any) -> dict[str, Any]:
    """Colour and line style of one oscillator's line (stable whatever the selection)."""
    try:
        k = int(oscillator) - 1
    except (TypeError, ValueError):
        k = 0
    return {
        "color": _OSC_COLORS[k % len(_OSC_COLORS)],
        "ls": _OSC_LINESTYLES[k % len(_OSC_LINESTYLES)],
    }


def fmt_value(value: Any) -> str:
    try:
        return f"{float(value):.6g}"
    except (TypeError, ValueError):
        return str(value)


def axis_label(obj: xr.DataArray, symbol: str, width: int | None = LABEL_WIDTH) -> str:
    """``"<long_name> <symbol> [<units>]"``, e.g. ``"belt velocity v0 [m s-1]"``.

    The symbol is left out when it is already a word of ``long_name`` (``stuck``, "mass
    stuck to the belt"), the units of a flag variable (CF ``flag_values``, units ``"1"``)
    are left out, and a label longer than ``width`` characters is wrapped onto several
    lines (never inside a word or after a hyphen) so that it fits beside narrow panels.
    """
    long_name = str(obj.attrs.get("long_name") or "")
    if not long_name or symbol in long_name.split():
        label = long_name or symbol
    else:
        label = f"{long_name} {symbol}"
    units = obj.attrs.get("units")
    if units not in (None, "") and not ("flag_values" in obj.attrs and str(units) == "1"):
        label += f" [{units}]"
    if width is None or len(label) <= width:
        return label
    return textwrap.fill(label, width, break_on_hyphens=False, break_long_words=False)


def param_text(obj: xr.Dataset, names: Sequence[Hashable]) -> str:
    """``"T02 = 19.62 N, ..."`` for those ``names`` that are scalar coordinates of ``obj``."""
    parts = []
    for name in names:
        if name in obj.coords and obj.coords[name].ndim == 0:
            coord = obj.coords[name]
            units = coord.attrs.get("units", "")
            parts.append(f"{name} = {fmt_value(coord.values)}{' ' + units if units else ''}")
    return ", ".join(parts)


def new_axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """``ax`` and its figure, or a new figure with one axes of size ``figsize``."""
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
        return fig, ax
    if not isinstance(ax, Axes):
        raise TypeError(f"ax must be a matplotlib Axes, got {type(ax).__name__}")
    return ax.get_figure(), ax


def require_vars(ds: xr.Dataset, names: Sequence[str], what: str) -> None:
    missing = [n for n in names if n not in ds.data_vars]
    if missing:
        raise ValueError(
            f"{what} needs variable(s) {missing} in the Dataset; it has {sorted(map(str, ds))}"
        )


def flag_info(da: xr.DataArray, default_n: int) -> tuple[np.ndarray, list[str]]:
    """CF ``flag_values`` / ``flag_meanings`` of ``da`` (``class k`` when absent)."""
    values = np.asarray(da.attrs.get("flag_values", np.arange(default_n)), dtype=int).ravel()
    meanings = str(da.attrs.get("flag_meanings", "")).split()
    if len(meanings) != values.size:
        meanings = [f"class {v}" for v in values]
    return values, meanings


# ---------------------------------------------------------------------------------------
# oscillator selection
# ---------------------------------------------------------------------------------------


def with_oscillator_coord(obj: xr.Dataset) -> xr.Dataset:
    """``obj`` with an ``oscillator`` coordinate ``1..n`` if it has the dimension only."""
    if OSC_DIM in obj.dims and OSC_DIM not in obj.coords:
        return obj.assign_coords({OSC_DIM: np.arange(1, obj.sizes[OSC_DIM] + 1)})
    return obj


def oscillator_values(obj: xr.Dataset) -> list[Any]:
    """The labels of the ``oscillator`` coordinate (``[]`` without that dimension)."""
    if OSC_DIM in obj.coords:
        return np.asarray(obj[OSC_DIM].values).ravel().tolist()
    if OSC_DIM in obj.dims:
        return list(range(1, obj.sizes[OSC_DIM] + 1))
    return []


def is_label(value: Any) -> bool:
    """True for a single oscillator label (a real number, not a bool nor a sequence)."""
    return isinstance(value, Real | np.integer | np.floating) and not isinstance(value, bool)


def resolve_oscillators(
    available: Sequence[Any],
    value: Any,
    *,
    arg: str,
    default_max: int | None = MAX_DEFAULT_OSCILLATORS,
) -> list[Any]:
    """The oscillator labels selected by ``value`` (a label, a sequence of labels or None).

    ``None`` selects all of ``available``, at most the first ``default_max`` of them
    (with a ``UserWarning`` naming ``arg`` when that leaves some out, unless
    ``default_max`` is 1). Every label must be in ``available``; otherwise a
    ``ValueError`` names the argument ``arg`` and lists the choices.  The labels are
    returned as spelled in ``available`` (so that ``1.0`` selects the integer
    coordinate value ``1``).
    """
    available = list(available)
    if not available:
        raise ValueError(f"{arg}: the Dataset has no {OSC_DIM!r} dimension")
    if value is None:
        if default_max is None or len(available) <= default_max:
            return available
        if default_max > 1:  # one oscillator by default (a phase portrait) is no surprise
            warnings.warn(
                f"showing the first {default_max} of {len(available)} oscillators "
                f"({', '.join(map(str, available[:default_max]))}); pass {arg}=[...] to "
                f"choose others, e.g. {arg}={available[-default_max:]!r}",
                UserWarning,
                stacklevel=3,
            )
        return available[:default_max]
    wanted = [value] if is_label(value) or isinstance(value, str) else value
    try:
        wanted = list(wanted)
    except TypeError:
        raise ValueError(
            f"{arg}={value!r} must be an oscillator label or a list of labels; "
            f"choose from {available}"
        ) from None
    if not wanted:
        raise ValueError(f"{arg}={value!r} selects no oscillator; choose from {available}")
    missing = [w for w in wanted if not (is_label(w) and w in available)]
    if missing:
        which = "" if wanted == [value] else f" (oscillator(s) {missing})"
        raise ValueError(f"{arg}={value!r}{which} not available; choose from {available}")
    chosen = [available[available.index(w)] for w in wanted]
    if len(set(chosen)) != len(chosen):
        raise ValueError(f"{arg}={value!r} repeats an oscillator")
    return chosen


def resolve_oscillator(available: Sequence[Any], value: Any, *, arg: str = "oscillator") -> Any:
    """One oscillator label: ``value`` (checked) or the first of ``available`` when None."""
    if value is not None and not is_label(value):
        raise ValueError(f"{arg}={value!r} must be a single oscillator; choose from {available}")
    return resolve_oscillators(available, value, arg=arg, default_max=1)[0]


def select_oscillators(ds: xr.Dataset, var: str, oscillators: Any) -> xr.DataArray:
    """``ds[var]`` at one oscillator label (dimension dropped) or a list of labels."""
    da = ds[var]
    if OSC_DIM not in da.dims:
        raise ValueError(f"variable {var!r} has no {OSC_DIM!r} dimension (dims: {da.dims})")
    if isinstance(oscillators, list):
        return da.sel({OSC_DIM: oscillators})
    return da.sel({OSC_DIM: oscillators}, drop=True)


def side_legend(
    ax: Axes,
    handles: list[Any],
    extra: Sequence[tuple[Any, str]],
    *,
    legend: bool,
    title: str | None,
) -> Any:
    """The categories' legend to the right of a map (``handles``, then the labelled
    ``extra`` handles appended to them), or None when ``legend`` is False."""
    for handle, label in extra:
        handle.set_label(label)
        handles.append(handle)
    if not legend:
        return None
    return ax.legend(
        handles=handles,
        loc="upper left",
        bbox_to_anchor=(1.02, 1.0),
        borderaxespad=0.0,
        fontsize="small",
        title=title,
        title_fontsize="small",
        frameon=False,
    )
