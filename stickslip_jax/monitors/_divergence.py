"""The twin solve's reduction: the largest ``|x_i - x~_i|`` over the analysis window."""

from __future__ import annotations

import jax.numpy as jnp

from ..numerics import AbstractMonitor, hermite_extrema

__all__ = ["DivergenceMonitor"]


class DivergenceMonitor(AbstractMonitor):
    """Largest ``|x_i - x~_i|`` over the window between copy 0 and copy 1, shape ``(n,)``.

    From the cubic Hermite interpolant of the difference over each step.
    """

    def init(self, t0, y0, args):
        return jnp.zeros((y0["q"].shape[1] // 2,), y0["q"].dtype)

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        d0 = y0["q"][0] - y0["q"][1]
        d1 = y1["q"][0] - y1["q"][1]
        lo, hi = hermite_extrema(d0[0::2], d1[0::2], d0[1::2], d1[1::2], t1 - t0)
        big = jnp.maximum(jnp.abs(lo), jnp.abs(hi))
        return jnp.where(t0 >= args.t_window, jnp.maximum(acc, big), acc)

    def adjust_state(self, acc, t0, t1, y1, args):
        return acc, y1
