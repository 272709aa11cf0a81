"""The local maxima of ``x_i`` in the analysis window, from the Hermite cubic of each step.

Inside a step ``[t0, t1]`` the cubic Hermite interpolant of ``x_i`` (positions and
velocities at both ends, as for the amplitudes) has a local maximum where its slope, a
quadratic in the normalised time ``s``, crosses zero from ``+`` to ``-``: the
*decreasing* root of the quadratic. A root at ``s = 1`` (a maximum exactly on a step
boundary, ``x_i' = 0`` there) belongs to that step and a root at ``s = 0`` to none, so
consecutive steps, which share the velocity at their common end, count it once. A stuck
mass moves with the belt (``x_i' = v0``, the cubic is a line): no root inside a stick,
nor at the end of a step into stick at ``v0 >= 0`` (the mass goes on with the belt).

**A stop at the top of a swing.** On a belt at rest (``v0 = 0``) a mass that stops
while moving forward, sticks, and leaves backwards (Den Hartog's forced oscillator with
stops) turns at the stick's position, with ``x_i' = 0`` over the whole stick instead of
an instant: that is a maximum, at the time it stopped and the position it stuck at. It
is known once the mass leaves: a stop that leaves forward (a stop on the way up) is
none, and one still stuck at ``t_end`` is not counted.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from ..numerics import AbstractMonitor, hermite_value

__all__ = ["MaximaMonitor", "chronological", "step_maximum"]


def step_maximum(p0, p1, m0, m1, h):
    """``(found, s)``: whether the step's Hermite cubic has a local maximum at a
    normalised time ``s`` in ``(0, 1]``, and ``s`` (arrays of the shape of ``p0``)."""
    # From the rise ``d = p1 - p0``, exactly 0 on a plateau: written from ``p0`` and
    # ``p1`` apart, XLA's fused multiply-adds left ``a`` and ``b`` of an ulp there, and a
    # mass at rest on a belt at rest (``m0 = m1 = 0``) got a maximum at ``s = 1``.
    d = p1 - p0
    a = 3 * h * (m0 + m1) - 6 * d
    b = 6 * d - h * (4 * m0 + 2 * m1)
    c = h * m0
    # slope(s) = a s^2 + b s + c; its decreasing root has slope'(s) = -sqrt(disc) < 0.
    disc = b * b - 4 * a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0))
    # (-b - sq) / (2 a), written without cancellation for either sign of b.
    den_pos = jnp.where(a == 0, 1, 2 * a)
    den_neg = jnp.where(sq - b == 0, 1, sq - b)
    s = jnp.where(b >= 0, (-b - sq) / den_pos, 2 * c / den_neg)
    exists = jnp.where(a == 0, b < 0, disc > 0)
    found = exists & (s > 0) & (s <= 1)
    return found, jnp.clip(s, 0, 1)


class MaximaMonitor(AbstractMonitor):
    """Values and times of the local maxima of every ``x_i`` in ``[t_window, t_end]``.

    Accumulator (copy 0 only): ``values`` and ``times``, ring buffers of shape
    ``(n, max_maxima)`` holding the latest ``max_maxima`` maxima of each oscillator
    (slot ``k mod max_maxima`` for the ``k``-th maximum; NaN where unfilled), and
    ``count``, ``(n,)``, the number of maxima found (more than ``max_maxima`` means the
    earliest ones were overwritten: see :func:`chronological`); ``stop_value``,
    ``stop_time``, ``(n,)``: a stop at the top of a swing not yet left (``stop_time``
    NaN when there is none).
    """

    max_maxima: int = eqx.field(static=True)

    def init(self, t0, y0, args):
        dtype = y0["q"].dtype
        n = y0["q"].shape[1] // 2
        nan = jnp.full((n, self.max_maxima), jnp.nan, dtype)
        # ``stop_*``: a stop at the top of a swing, a maximum if the mass leaves backwards.
        return {
            "values": nan,
            "times": nan,
            "count": jnp.zeros((n,), jnp.int32),
            "stop_value": jnp.zeros((n,), dtype),
            "stop_time": nan[:, 0],
        }

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        h = t1 - t0
        q0, q1 = y0["q"][0], y1["q"][0]
        x0, x1 = q0[0::2], q1[0::2]
        u0, u1 = q0[1::2], q1[1::2]
        found, s = step_maximum(x0, x1, u0, u1, h)
        # A mass that ends the step stuck on a belt at rest or moving forward goes on
        # with ``x_i' = v0 >= 0``: it does not turn back there. The end slope snapped to
        # ``v0 = 0`` put the root at ``s = 1`` or an ulp either side (a stop at the top
        # of a forced swing counted or not by rounding).
        was_stuck, now_stuck = y0["stuck"][0] > 0.5, y1["stuck"][0] > 0.5
        v_belt = args.system.belt_velocity()
        stopped = now_stuck & (v_belt >= 0)
        found = found & (t0 >= args.t_window) & ~stopped
        value = hermite_value(x0, x1, u0, u1, h, s)
        time = t0 + s * h
        # A stop at the top of a swing on a belt at rest (module docstring): pending from
        # the step into stick (entered moving forward), a maximum when the step out of
        # it ends moving backwards.
        stop = (v_belt == 0) & ~was_stuck & now_stuck & (u0 > 0)
        leave = was_stuck & ~now_stuck
        # (A NaN ``stop_time``, no stop pending, fails the comparison.)
        turned = leave & (u1 < 0) & (acc["stop_time"] >= args.t_window)
        found = found | turned
        value = jnp.where(turned, acc["stop_value"], value)
        time = jnp.where(turned, acc["stop_time"], time)
        count = acc["count"]
        slot = jnp.arange(self.max_maxima, dtype=jnp.int32)
        write = found[:, None] & (slot[None, :] == (count % self.max_maxima)[:, None])
        return {
            "values": jnp.where(write, value[:, None], acc["values"]),
            "times": jnp.where(write, time[:, None], acc["times"]),
            "count": count + found.astype(jnp.int32),
            "stop_value": jnp.where(stop, x1, acc["stop_value"]),
            "stop_time": jnp.where(stop, t1, jnp.where(leave, jnp.nan, acc["stop_time"])),
        }

    def adjust_state(self, acc, t0, t1, y1, args):
        return acc, y1


def chronological(acc: dict) -> tuple:
    """``(values, times, stored)`` of a :class:`MaximaMonitor` accumulator in time order
    (oldest first, NaN after the ``stored = min(count, max_maxima)`` filled slots)."""
    size = acc["values"].shape[-1]
    count = acc["count"]
    start = jnp.where(count > size, count % size, 0)
    index = (start[:, None] + jnp.arange(size, dtype=jnp.int32)[None, :]) % size
    values = jnp.take_along_axis(acc["values"], index, axis=-1)
    times = jnp.take_along_axis(acc["times"], index, axis=-1)
    return values, times, jnp.minimum(count, size)
