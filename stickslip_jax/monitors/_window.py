"""The nominal solve's reductions: extrema of ``x_i`` and stick intervals in the window.

Awrejcewicz, Dzyubak & Grebogi (2005): the characteristic amplitudes ``A_i`` (section 3)
and the stick intervals ``x_i' = v0`` (section 4, eq. (4)).
"""

from __future__ import annotations

import jax.numpy as jnp

from ..numerics import AbstractMonitor, Args, forces_of, hermite_extrema

__all__ = ["WindowMonitor", "close_stick_statistics"]


class WindowMonitor(AbstractMonitor):
    """Extrema of ``x_i`` and stick-interval statistics over the analysis window.

    Accumulator (arrays of shape ``(n,)``, one entry per mass, copy 0 only):

    - ``xmin``, ``xmax``: extrema of ``x_i`` over ``[t_window, t_end]`` from the cubic
      Hermite interpolant of each step (positions and velocities at both ends).
    - ``start``: start of the current stick interval (linear interpolation of ``w_i``
      at the sign change; the step end otherwise).
    - ``pending``: break-away time of the current interval, where ``|F_i| - F_s,i``
      crossed zero (linear interpolation in the step); ``inf`` while held.
    - ``longest``, ``count``, ``total``: longest interval, number of intervals and total
      stuck time, each counting only the part of an interval inside the window.
    """

    def init(self, t0, y0, args):
        stuck = y0["stuck"][0] > 0.5
        dtype = y0["q"].dtype
        n = stuck.shape[0]
        inf = jnp.full((n,), jnp.inf, dtype)
        return {
            "xmin": inf,
            "xmax": -inf,
            "start": jnp.where(stuck, jnp.asarray(t0, dtype), inf),
            "pending": inf,
            "longest": jnp.zeros((n,), dtype),
            "count": jnp.zeros((n,), jnp.int32),
            "total": jnp.zeros((n,), dtype),
        }

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        system = args.system
        h = t1 - t0
        q0, q1 = y0["q"][0], y1["q"][0]
        x0, x1 = q0[0::2], q1[0::2]
        u0, u1 = q0[1::2], q1[1::2]
        in_window = t0 >= args.t_window
        lo, hi = hermite_extrema(x0, x1, u0, u1, h)
        xmin = jnp.where(in_window, jnp.minimum(acc["xmin"], lo), acc["xmin"])
        xmax = jnp.where(in_window, jnp.maximum(acc["xmax"], hi), acc["xmax"])

        limit = system.static_limits()
        g0 = jnp.abs(forces_of(system, t0, q0[None])[0]) - limit
        g1 = jnp.abs(forces_of(system, t1, q1[None])[0]) - limit
        s0 = y0["stuck"][0] > 0.5
        s1 = y1["stuck"][0] > 0.5
        # Break-away candidate while stuck.
        frac_g = jnp.clip(-g0 / jnp.where(g1 == g0, 1, g1 - g0), 0, 1)
        up = s0 & (g0 <= 0) & (g1 > 0)
        pending = jnp.where(up, t0 + h * frac_g, acc["pending"])
        pending = jnp.where(s0 & (g0 > 0) & ~jnp.isfinite(pending), t0, pending)
        pending = jnp.where(s1 & (g1 <= 0), jnp.inf, pending)
        # Entry into stick.
        v0 = system.belt_velocity()
        w0 = v0 - u0
        w1 = v0 - y1_raw["q"][0][1::2]
        frac_w = jnp.clip(w0 / jnp.where(w0 == w1, 1, w0 - w1), 0, 1)
        t_enter = jnp.where(w0 * w1 < 0, t0 + h * frac_w, t1)
        entered = ~s0 & s1
        start = jnp.where(entered, t_enter, acc["start"])
        # Exit from stick: close the interval at the break-away time.
        exited = s0 & ~s1
        t_exit = jnp.where(jnp.isfinite(pending), pending, t0)
        length = _window_overlap(start, t_exit, args)
        longest = jnp.where(exited, jnp.maximum(acc["longest"], length), acc["longest"])
        count = acc["count"] + (exited & (length > 0)).astype(jnp.int32)
        total = acc["total"] + jnp.where(exited, length, 0)
        start = jnp.where(exited, jnp.inf, start)
        pending = jnp.where(exited, jnp.inf, pending)
        return {
            "xmin": xmin,
            "xmax": xmax,
            "start": start,
            "pending": pending,
            "longest": longest,
            "count": count,
            "total": total,
        }

    def adjust_state(self, acc, t0, t1, y1, args):
        return acc, y1


def _window_overlap(start, end, args: Args):
    """Length of ``[start, end]`` inside the window, zero when disjoint or empty."""
    lo = jnp.maximum(start, args.t_window)
    hi = jnp.minimum(end, args.t_end)
    return jnp.where(jnp.isfinite(start), jnp.maximum(hi - lo, 0), 0)


def close_stick_statistics(acc: dict, y_final: dict, args: Args) -> dict:
    """Close a stick interval still open at the end of the solve (at ``t_end``)."""
    open_ = y_final["stuck"][0] > 0.5
    end = jnp.where(jnp.isfinite(acc["pending"]), acc["pending"], args.t_end)
    length = _window_overlap(acc["start"], end, args)
    length = jnp.where(open_, length, 0)
    return {
        "longest": jnp.maximum(acc["longest"], length),
        "count": acc["count"] + (length > 0).astype(jnp.int32),
        "total": acc["total"] + length,
    }
