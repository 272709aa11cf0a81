"""Exact local maxima of ``x_i`` and the periodicity of their sequence (NumPy only).

The reference for the library's ``"maxima"`` indicator: the maxima come from the
located ``v_i = 0`` instants of :func:`~stickslip_jax.testing.solve_exact` (``x_i`` is
C^1, so every interior local maximum has ``v_i = 0``) where ``v_i`` changes sign from
``+`` to ``-``, and, on a belt at rest, from its stick intervals: a stick entered with
``v_i > 0`` and left with ``v_i < 0`` is a top of the swing held for a while (a maximum
at its start, at the stuck position). The period test is a plain loop over candidate
orders.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ._exact import ExactSolution

__all__ = ["exact_maxima", "sequence_period"]


def exact_maxima(
    sol: ExactSolution, i: int, t_lo: float, t_hi: float, *, probe: float = 1e-7
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(times, values)`` of the local maxima of ``x_i`` (0-based ``i``) in
    ``[t_lo, t_hi]``: the ``v_i = 0`` events where ``v_i`` is positive ``probe`` before
    and negative ``probe`` after; on a belt at rest (``v0 = 0``) also the stick intervals
    starting in ``[t_lo, t_hi]`` and ending before ``t_hi`` with ``v_i`` positive
    ``probe`` before their start and negative ``probe`` after their end (the time they
    start, the position held)."""
    times, values = [], []
    for seg in sol.segments:
        tz, xz = seg.vzero_t[i], seg.vzero_x[i]
        keep = (tz >= t_lo) & (tz <= t_hi)
        times.extend(tz[keep].tolist())
        values.extend(xz[keep].tolist())
    t = np.asarray(times, float)
    x = np.asarray(values, float)
    if t.size:
        lo = np.clip(t - probe, 0.0, sol.t_end)
        hi = np.clip(t + probe, 0.0, sol.t_end)
        is_max = (sol.sample(lo)[:, 2 * i + 1] > 0) & (sol.sample(hi)[:, 2 * i + 1] < 0)
        t, x = t[is_max], x[is_max]
    if sol.system.v0 == 0:
        held = [(a, b) for a, b in sol.stick_intervals[i] if t_lo <= a <= t_hi and b < t_hi]
        if held:
            start, end = np.array(held, float).T
            before = sol.sample(np.clip(start - probe, 0.0, sol.t_end))[:, 2 * i + 1]
            after = sol.sample(np.clip(end + probe, 0.0, sol.t_end))[:, 2 * i + 1]
            top = (before > 0) & (after < 0)
            t = np.concatenate([t, start[top]])
            x = np.concatenate([x, sol.sample(start[top])[:, 2 * i]])
    order = np.argsort(t, kind="stable")
    return t[order], x[order]


def sequence_period(
    times: NDArray[np.float64],
    values: NDArray[np.float64],
    scale: float,
    *,
    tolerance: float = 1e-3,
    max_order: int = 16,
    cycles: int = 2,
) -> tuple[int, float]:
    """``(order, period)`` of a sequence of maxima: the smallest ``p`` whose shifted
    sequence stays within ``tolerance * scale`` of itself, seen over at least
    ``cycles + 1`` periods, and its return time over the most whole periods it holds,
    ``(t_last - t_{last - j p}) / j``; ``(0, nan)`` when none."""
    m = len(values)
    for p in range(1, max_order + 1):
        if m < (cycles + 1) * p:
            break
        if all(abs(values[k + p] - values[k]) <= tolerance * scale for k in range(m - p)):
            whole = (m - 1) // p  # whole periods from the same phase to the last maximum
            return p, float((times[m - 1] - times[m - 1 - whole * p]) / whole)
    return 0, math.nan
