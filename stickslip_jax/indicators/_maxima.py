"""Orbit-diagram maxima and periodicity: the local maxima of ``x_i`` in the window.

The most common figure of friction-oscillator papers is the orbit (bifurcation)
diagram: the local maxima of a mass's position in the steady window against a swept
parameter. Here they come from a reduction inside the nominal solve
(:class:`~stickslip_jax.monitors.MaximaMonitor`, no stored trajectory), and their
sequence gives the order of the periodic motion.
"""

from __future__ import annotations

from typing import Any, ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..monitors import MaximaMonitor, chronological
from ._base import AbstractMonitoringIndicator, Variable, flags, integer, number
from ._twin import twin_verdict

__all__ = ["DEFAULT_MAXIMA_TOLERANCE", "MaximaIndicator", "periodicity_meanings", "repeat_order"]

#: Default ``tolerance`` of the period test (relative to ``A_i``) per dtype: about five
#: times the largest error of a maximum at the dtype's default solver tolerances against
#: the exact solution (float64: 1.05e-3 A_i on the line T01 = 30, T02 = 19.62; float32:
#: 9.6e-3 A_i at v0 = 2.6 there).
DEFAULT_MAXIMA_TOLERANCE: dict[str, float] = {"float64": 5e-3, "float32": 5e-2}


def periodicity_meanings(max_order: int) -> tuple[str, ...]:
    """The categories of ``periodicity``: ``no_maxima`` (0), ``period_1`` ..
    ``period_{max_order}`` (1 .. max_order), ``aperiodic_regular``, ``chaotic``."""
    return (
        "no_maxima",
        *(f"period_{p}" for p in range(1, max_order + 1)),
        "aperiodic_regular",
        "chaotic",
    )


def repeat_order(values, times, stored, scale, tolerance, max_order: int, cycles: int):
    """``(order, period)`` of one sequence of maxima (oldest first, ``stored`` valid).

    ``order``: the smallest ``p <= max_order`` with ``|m_{k+p} - m_k| <= tolerance *
    scale`` for every ``k`` and at least ``(cycles + 1) p`` maxima; 0 if none.
    ``period``: the return time ``(t_last - t_{last - j p}) / j`` over the most whole
    periods ``j`` the sequence holds; NaN when ``order`` is 0.
    """
    size = values.shape[-1]
    k = jnp.arange(size, dtype=jnp.int32)
    order = jnp.zeros((), jnp.int32)
    for p in range(max_order, 0, -1):  # static; the smallest matching p wins
        later = jnp.roll(values, -p)
        pair = k + p < stored
        close = jnp.abs(later - values) <= tolerance * scale
        ok = jnp.all(close | ~pair) & (stored >= (cycles + 1) * p)
        order = jnp.where(ok, p, order)
    last = jnp.maximum(stored - 1, 0)
    safe = jnp.maximum(order, 1)
    j = jnp.maximum(last // safe, 1)
    first = jnp.clip(last - j * safe, 0, size - 1)
    span = times[last] - times[first]
    period = jnp.where(order > 0, span / j.astype(values.dtype), jnp.nan)
    return order, period


class MaximaIndicator(AbstractMonitoringIndicator):
    r"""The local maxima of every ``x_i`` in the analysis window and their periodicity.

    **Maxima.** In every accepted step of the nominal solve inside the window, the
    cubic Hermite interpolant of ``x_i`` (the one the amplitudes use) has a local
    maximum where its slope crosses zero from ``+`` to ``-``; its value and time go to
    a fixed-size per-lane ring buffer of ``max_maxima`` entries per oscillator, which
    keeps the latest ones. ``n_maxima`` counts all of them, ``maxima_overflow`` those
    overwritten (never silent: raise ``max_maxima`` when it is not 0).

    **Periodicity.** ``period_order`` is the number of distinct maxima per period: the
    smallest ``p <= max_order`` such that the sequence repeats after ``p`` maxima,

    .. math:: |m_{k+p} - m_k| \le \mathrm{tolerance}\, A_i \quad \text{for every } k,

    over at least ``cycles + 1`` periods (1 for a simple stick-slip cycle, 2 after a
    period doubling), 0 when it never repeats in the window (quasi-periodic, chaotic or
    not yet settled); ``period`` [s] is the return time of the repeating sequence.
    With the twin test's verdict (eq. (6), from the shared twin solve, which this
    indicator uses) every oscillator gets one ``periodicity`` category:
    ``period_p`` when its maxima repeat (whatever the twin test says: a twin that
    settles on the same cycle with a phase shift diverges without chaos), else
    ``chaotic`` when the twin test says so, else ``aperiodic_regular``; ``no_maxima``
    when ``x_i`` has no maximum in the window (an equilibrium, or a mass that never
    turns back). On a belt at rest a stop at the top of a swing (``x_i'`` from ``+`` to
    0, stuck, then ``-``; Den Hartog's forced oscillator with stops) is a maximum, at the
    time it stopped and the position it stuck at (``monitors.MaximaMonitor``).

    **Options:** ``max_maxima`` (static, default 32: the section's busiest point
    has 24 maxima in the 60 s window), ``max_order`` (static, default 10), ``cycles``
    (static, default 2; ``(cycles + 1) * max_order <= max_maxima``), ``tolerance``
    (relative to ``A_i``; default ``DEFAULT_MAXIMA_TOLERANCE``: ``5e-3`` in float64, ``5e-2`` in
    float32, about five times the largest error of a maximum at the default solver
    tolerances against the exact solution; traced). In float32 a period doubling whose
    maxima differ by less than 5 % of ``A_i`` reads as period 1: use float64 for
    periodicity near bifurcations.

    **Performance.** One decreasing root of a quadratic and a masked write into the
    buffer per step and oscillator: at most 10% more time on the paper's section
    (benchmarks/RESULTS.md, the maxima section).
    """

    name: ClassVar[str] = "maxima"
    uses_twin: ClassVar[bool] = True
    max_maxima: int = eqx.field(default=32, static=True)
    max_order: int = eqx.field(default=10, static=True)
    cycles: int = eqx.field(default=2, static=True)
    tolerance: Any = None

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "MaximaIndicator"
        size = integer(owner, "max_maxima", self.max_maxima, 1)
        order = integer(owner, "max_order", self.max_order, 1)
        cycles = integer(owner, "cycles", self.cycles, 1)
        if (cycles + 1) * order > size:
            raise ValueError(
                f"{owner}: `max_maxima` ({size}) must hold (cycles + 1) * max_order = "
                f"{(cycles + 1) * order} maxima."
            )
        if order > 100:
            raise ValueError(f"{owner}: `max_order` must be at most 100, got {order}.")
        dt = np.dtype(dtype)
        tol = DEFAULT_MAXIMA_TOLERANCE[dt.name] if self.tolerance is None else self.tolerance
        tol = number(owner, "tolerance", tol)
        return MaximaIndicator(
            max_maxima=size,
            max_order=order,
            cycles=cycles,
            tolerance=jnp.asarray(tol, dt),
        )

    def config(self):
        return {
            "maxima_max_maxima": self.max_maxima,
            "maxima_max_order": self.max_order,
            "maxima_cycles": self.cycles,
            "maxima_tolerance": float(self.tolerance),
        }

    def nominal_monitor(self):
        return MaximaMonitor(self.max_maxima)

    def variables(self):
        buffer = ("maximum", self.max_maxima)
        return (
            Variable(
                "maxima",
                {
                    "long_name": "local maxima of x_i in the analysis window, oldest first "
                    "(NaN-padded)",
                    "units": "m",
                },
                per_oscillator=True,
                trailing=buffer,
            ),
            Variable(
                "maxima_time",
                {"long_name": "times of the local maxima of x_i (NaN-padded)", "units": "s"},
                per_oscillator=True,
                trailing=buffer,
            ),
            Variable(
                "n_maxima",
                {"long_name": "number of local maxima of x_i in the analysis window", "units": "1"},
                per_oscillator=True,
                kind="count",
            ),
            Variable(
                "maxima_overflow",
                {
                    "long_name": "earliest local maxima not kept (more than max_maxima)",
                    "units": "1",
                },
                per_oscillator=True,
                kind="count",
            ),
            Variable(
                "period_order",
                {
                    "long_name": "distinct maxima of x_i per period (0: no repetition in the "
                    "window)",
                    "units": "1",
                },
                per_oscillator=True,
                kind="count",
            ),
            Variable(
                "period",
                {"long_name": "return time of the repeating sequence of maxima", "units": "s"},
                per_oscillator=True,
            ),
            Variable(
                "periodicity",
                {
                    "long_name": "periodicity of x_i (period-n, aperiodic regular, chaotic by "
                    "the twin test)",
                    "units": "1",
                    **flags(periodicity_meanings(self.max_order)),
                },
                per_oscillator=True,
                kind="flag",
            ),
        )

    def twin_times(self, protocol):
        return None

    def compute(self, point):
        acc = point.monitors[self.name]
        values, times, stored = chronological(acc)
        scale = point.amplitude

        def one(v, t, s, a):
            return repeat_order(v, t, s, a, self.tolerance, self.max_order, self.cycles)

        order, period = jax.vmap(one)(values, times, stored, scale)
        _, chaotic = twin_verdict(point)
        category = jnp.where(
            order > 0,
            order,
            jnp.where(chaotic, self.max_order + 2, self.max_order + 1),
        )
        category = jnp.where(acc["count"] == 0, 0, category).astype(jnp.int8)
        return {
            "maxima": values,
            "maxima_time": times,
            "n_maxima": acc["count"],
            "maxima_overflow": acc["count"] - stored,
            "period_order": order,
            "period": period,
            "periodicity": category,
        }
