"""Exact versions of the paper's chaos and stick-slip indicators, the separation of two
nearby exact solutions and Benettin's exponent on the exact flow (for Lyapunov-exponent
checks)."""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._convert import resolve_system
from ._exact import solve_exact

__all__ = ["benettin_exponent", "reference_indicators", "separation_growth", "stick_class"]

_COMPONENT = re.compile(r"([xv])([1-9][0-9]*)")


def stick_class(max_stick_time: float, has_stick: bool) -> int:
    """Stick class of the paper's Figures 5/6.

    Returns:
        0 = no stick (slip-slip), 1 = max < 0.5, 2 = 0.5 <= max < 2,
        3 = 2 <= max < 5, 4 = max >= 5.
    """
    if not has_stick:
        return 0
    if max_stick_time < 0.5:
        return 1
    if max_stick_time < 2.0:
        return 2
    if max_stick_time < 5.0:
        return 3
    return 4


def _clip_intervals(
    intervals: Sequence[tuple[float, float]], t_lo: float, t_hi: float
) -> list[tuple[float, float]]:
    out = []
    for a, b in intervals:
        lo, hi = max(a, t_lo), min(b, t_hi)
        if hi > lo:
            out.append((lo, hi))
    return out


def _twin_state(
    y0: NDArray[np.float64], amp: NDArray[np.float64], perturbation: float, components: Any
) -> NDArray[np.float64]:
    """``y0`` with the named components (default every position) shifted by
    ``perturbation * A_k``, ``k`` the mass of the component."""
    n = amp.size
    names = [f"x{k}" for k in range(1, n + 1)] if components is None else list(components)
    out = y0.copy()
    for name in names:
        match = _COMPONENT.fullmatch(str(name))
        if match is None or not 1 <= int(match.group(2)) <= n:
            raise ValueError(
                f"twin component {name!r} is not one of x1 .. x{n}, v1 .. v{n} (1-based)"
            )
        k = int(match.group(2)) - 1
        out[2 * k + (0 if match.group(1) == "x" else 1)] += perturbation * amp[k]
    return out


def reference_indicators(
    system: Any,
    *,
    y0: ArrayLike | None = None,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    alpha: float = 1.0 / 3.0,
    delta: float = 0.1,
    perturbation: float = 0.005,
    dt_sample: float = 1e-3,
    rtol: float = 1e-11,
    atol: float = 1e-12,
    twin_components: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Exact versions of the paper's chaos and stick-slip indicators.

    * ``A_i = (max x_i - min x_i) / 2`` over the window ``[t_transient, t_end]``
      (exact extrema) of the nominal trajectory.
    * Twin trajectory from ``y0`` shifted by ``perturbation * A_i`` in every position
      ``x_i`` (``twin_components=None``) or in the named components (``"x1"``, ``"v2"``,
      ...; ``vk`` is shifted by ``perturbation * A_k``);
      ``D_i = max |x_i - x~_i| / A_i`` over a uniform grid of step ``dt_sample``
      covering the window; ``chaotic_i = D_i > alpha``.
    * Stick intervals of the nominal trajectory clipped to the window; ``brief_stick_i``
      is condition (5) of the paper, ``|v0| max_stick_i > delta A_i``.

    Args:
        system: An :class:`ExactSystem`, :class:`Params` or library model.
        y0: Initial state (``None``: the system's default, see :func:`solve_exact`).

    Returns:
        A dict with (per-oscillator arrays have shape ``(n,)``, index 0 = ``x1``):

        ``A``, ``D``, ``max_abs_diff`` (``max |x_i - x~_i|``), ``x_min``, ``x_max``,
        ``chaotic`` (bool), ``hyperchaotic`` (bool scalar: at least two oscillators are
        chaotic), ``max_stick_time``, ``stick_count`` (int), ``stick_fraction``,
        ``stick_class`` (int), ``brief_stick`` (bool), ``stick_intervals`` (raw nominal
        intervals over ``[0, t_end]``, one list per mass), ``stick_intervals_window``
        (clipped), ``twin_stick_intervals``, ``n_events`` / ``n_events_twin`` (number of
        switches), ``n_segments``, ``window`` and ``params`` (the ``system`` given).
        If ``A_i == 0``, ``D_i`` is 0 when the twin coincides and ``inf`` otherwise.
    """
    if not 0.0 <= t_transient < t_end:
        raise ValueError("need 0 <= t_transient < t_end")
    nominal = solve_exact(system, y0, t_end, rtol=rtol, atol=atol)
    n = nominal.system.n
    ext = [nominal.extrema(i, t_transient, t_end) for i in range(n)]
    x_min = np.array([e[0] for e in ext])
    x_max = np.array([e[1] for e in ext])
    amp = 0.5 * (x_max - x_min)

    y_twin = _twin_state(nominal.y0, amp, perturbation, twin_components)
    twin = solve_exact(system, y_twin, t_end, rtol=rtol, atol=atol)

    n_grid = max(1, round((t_end - t_transient) / dt_sample))
    ts = np.linspace(t_transient, t_end, n_grid + 1)
    ya = nominal.sample(ts)[:, 0::2]
    yb = twin.sample(ts)[:, 0::2]
    max_diff = np.max(np.abs(ya - yb), axis=0)
    div = np.empty(n)
    for i in range(n):
        if amp[i] > 0.0:
            div[i] = max_diff[i] / amp[i]
        else:
            div[i] = 0.0 if max_diff[i] == 0.0 else math.inf
    chaotic = div > alpha

    window = t_end - t_transient
    clipped = [_clip_intervals(nominal.stick_intervals[i], t_transient, t_end) for i in range(n)]
    lengths = [np.array([b - a for a, b in c], dtype=float) for c in clipped]
    max_stick = np.array([ln.max() if ln.size else 0.0 for ln in lengths])
    count = np.array([ln.size for ln in lengths], dtype=int)
    fraction = np.array([ln.sum() / window for ln in lengths])
    classes = np.array([stick_class(max_stick[i], count[i] > 0) for i in range(n)], dtype=int)
    brief = abs(nominal.system.v0) * max_stick > delta * amp

    return {
        "A": amp,
        "D": div,
        "max_abs_diff": max_diff,
        "x_min": x_min,
        "x_max": x_max,
        "chaotic": chaotic,
        "hyperchaotic": bool(np.count_nonzero(chaotic) >= 2),
        "max_stick_time": max_stick,
        "stick_count": count,
        "stick_fraction": fraction,
        "stick_class": classes,
        "brief_stick": brief,
        "stick_intervals": [list(nominal.stick_intervals[i]) for i in range(n)],
        "stick_intervals_window": clipped,
        "twin_stick_intervals": [list(twin.stick_intervals[i]) for i in range(n)],
        "n_events": nominal.n_events,
        "n_events_twin": twin.n_events,
        "n_segments": len(nominal.segments),
        "window": (float(t_transient), float(t_end)),
        "params": system,
    }


def separation_growth(
    system: Any,
    y0: ArrayLike | None,
    d0: float | ArrayLike,
    t_end: float,
    ts: ArrayLike,
    *,
    positions_only: bool = False,
    rtol: float = 1e-11,
    atol: float = 1e-12,
) -> NDArray[np.float64]:
    """Distance ``|y(t) - y~(t)|`` between two exact solutions started ``d0`` apart.

    For a chaotic trajectory ``log |y - y~|`` grows (on average) like ``lambda_1 t``
    until it saturates at the attractor's size, so the slope of ``log`` of the result
    over the growth phase estimates the largest Lyapunov exponent ``lambda_1``.

    Args:
        system: An :class:`ExactSystem`, :class:`Params` or library model.
        y0: Initial state of the nominal solution (``None``: the system's default).
        d0: A number: the twin starts at ``y0 + d0 e`` with ``e`` the unit vector along
            every position (``(1, 0, 1, 0, ...) / sqrt(n)``); or the perturbation vector
            itself, shape ``(2n,)``.
        t_end: Final time of both solutions.
        ts: Times in ``[0, t_end]`` at which the distance is returned.
        positions_only: Measure the distance in the positions only (default: the whole
            state, Euclidean norm).
        rtol, atol: Tolerances of DOP853.

    Returns:
        The distances at ``ts``, shape ``(len(ts),)``.
    """
    s, default = resolve_system(system)
    if y0 is None:
        y0 = default
    if y0 is None:
        raise ValueError("y0 is required for an ExactSystem")
    base = np.array(y0, dtype=float).reshape(-1)
    d = np.asarray(d0, dtype=float)
    if d.ndim == 0:
        e = np.zeros(2 * s.n)
        e[0::2] = 1.0 / math.sqrt(s.n)
        d = float(d) * e
    d = d.reshape(2 * s.n)
    nominal = solve_exact(s, base, t_end, rtol=rtol, atol=atol)
    twin = solve_exact(s, base + d, t_end, rtol=rtol, atol=atol)
    diff = nominal.sample(ts) - twin.sample(ts)
    if positions_only:
        diff = diff[:, 0::2]
    return np.sqrt(np.sum(diff * diff, axis=1))


def benettin_exponent(
    system: Any,
    y0: ArrayLike | None,
    duration: float,
    *,
    transient: float = 60.0,
    segment: float = 1.0,
    d0: float = 1e-9,
) -> float:
    """Benettin's largest Lyapunov exponent on the exact flow [1/time].

    After ``transient``, a separation ``d0`` along ``(1, ..., 1) / sqrt(2 n)`` is
    integrated with the nominal solution over ``segment`` at a time, its growth
    ``log(d / d0)`` summed and the separation scaled back to ``d0`` along its new
    direction, over ``duration`` in all.

    Args:
        system: An :class:`ExactSystem`, :class:`Params` or library model.
        y0: Initial state (``None``: the system's default).
        duration: Accumulation time after the transient.
    """
    s, default = resolve_system(system)
    y0 = default if y0 is None else y0
    if y0 is None:
        raise ValueError("y0 is required for an ExactSystem")
    y = np.asarray(solve_exact(s, y0, transient).y_final, dtype=float)
    u, total = np.ones(y.size) / np.sqrt(y.size), 0.0
    for _ in range(round(duration / segment)):
        a = solve_exact(s, y, segment).y_final
        diff = solve_exact(s, y + d0 * u, segment).y_final - a
        d = np.linalg.norm(diff)
        total, u, y = total + np.log(d / d0), diff / d, a
    return total / duration
