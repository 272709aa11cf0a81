"""Exact local maxima of ``x_i`` and the periodicity of their sequence (NumPy only).

The reference for the library's ``"maxima"`` indicator: the maxima come from the
located ``v_i = 0`` instants of :func:`~stickslip_jax.testing.solve_exact` (``x_i`` is
C^1, so every interior local maximum has ``v_i = 0``) where ``v_i`` changes sign from
``+`` to ``-``; the period test is a plain loop over candidate orders.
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
    and negative ``probe`` after."""
    times, values = [], []
    for seg in sol.segments:
        tz, xz = seg.vzero_t[i], seg.vzero_x[i]
        keep = (tz >= t_lo) & (tz <= t_hi)
        times.extend(tz[keep].tolist())
        values.extend(xz[keep].tolist())
    t = np.asarray(times, float)
    x = np.asarray(values, float)
    order = np.argsort(t, kind="stable")
    t, x = t[order], x[order]
    if t.size == 0:
        return t, x
    lo = np.clip(t - probe, 0.0, sol.t_end)
    hi = np.clip(t + probe, 0.0, sol.t_end)
    before = sol.sample(lo)[:, 2 * i + 1]
    after = sol.sample(hi)[:, 2 * i + 1]
    is_max = (before > 0) & (after < 0)
    return t[is_max], x[is_max]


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
