"""Benettin's largest Lyapunov exponent on the non-smooth (smoothed and projected) flow."""

from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..numerics import AbstractMonitor, solve_copies
from ._base import AbstractIndicator, Variable, failed_attrs, number, status_variable
from ._benettin import (
    DEFAULT_LYAPUNOV_DURATION,
    DEFAULT_LYAPUNOV_TOL,
    DEFAULT_SEPARATION,
    benettin_exponent,
    benettin_init,
    benettin_renormalise,
)

__all__ = ["LyapunovExponent", "LyapunovMonitor"]


class LyapunovMonitor(AbstractMonitor):
    """Benettin's renormalisation of copy 1 against copy 0 of a stick-slip solve.

    Uses the :meth:`AbstractMonitor.adjust_state` hook: at a step end due for a
    renormalisation it rescales ``q[1] - q[0]`` (every component) to
    ``separation``; the stick flags of each copy are left to the projection. The
    accumulation starts at ``args.t_window`` (the Lyapunov transient).
    """

    renormalisation: Float[Array, ""]
    separation: Float[Array, ""]

    def init(self, t0, y0, args):
        return benettin_init(t0, self.renormalisation, y0["q"].dtype)

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        return acc

    def adjust_state(self, acc, t0, t1, y1, args):
        acc, q = benettin_renormalise(
            acc, t1, y1["q"], self.renormalisation, self.separation, args.t_window
        )
        return acc, {"q": q, "stuck": y1["stuck"]}


class LyapunovExponent(AbstractIndicator):
    r"""Largest Lyapunov exponent by Benettin's method on the non-smooth flow.

    A nominal copy from ``y0`` and a perturbed copy ``separation`` away along ``(1, ...,
    1) / sqrt(2 n)`` in ``(x_1, x_1', ..., x_n, x_n')`` (m and m/s) are integrated
    *jointly* (one solve of ``C = 2`` copies, one step-size sequence) on the same
    regularised system as the twin test: smoothed friction plus the sticking projection
    applied to each copy after every step. At the first step end after every
    ``renormalisation`` seconds (and at ``transient``, where a step ends) the separation
    ``d_k`` is rescaled back to ``separation`` along its current direction; after
    ``transient``

    .. math:: \lambda = \frac{1}{t - t_{ref}} \sum_k \ln\frac{d_k}{d_0}

    (natural log, actual elapsed time, last partial interval included). Finite
    differences of the projected flow include the saltation of the stick entries
    (both copies' relative velocities are set to zero) that a tangent-linear solve
    through the switch would miss. Data variable ``lyapunov`` [s-1], per point.

    **Options** (keyword arguments):

    - ``transient``: start of the accumulation [s]; default the protocol's
      ``t_transient`` (paper: 60 s).
    - ``time``: end of the solve [s]; default ``transient + 300`` s
      (``DEFAULT_LYAPUNOV_DURATION``), five times the twin test's 60 s window. Over a
      short window the finite-time exponent of a periodic orbit is biased by
      ``ln(|f(y_end)| / |f(y_ref)|) / (t - t_ref)`` (the separation ends up along the
      flow, whose speed varies around the cycle): over the paper's 60 s window
      (``time = 120``) the paper's regular points of Figs. 9-11 give 0.007 .. 0.015
      s-1, overlapping the 0.032 s-1 of the chaotic point of Fig. 7; over 300 s they
      give -0.00001 .. 0.0043 s-1 and Fig. 7 0.052 s-1 (over 1000 s: ``|lambda| <=
      0.0003`` and 0.058 s-1; Benettin on the exact flow: 0.0575-0.0596).
      Cost is linear in ``time``.
    - ``renormalisation``: period of the renormalisation [s]; default 1 s (a third
      of a typical oscillation; growth factors stay below ``e`` for ``lambda < 1``).
    - ``separation``: initial and renormalised separation ``d0``; default ``1e-6``
      in float64 (``1e-3`` in float32, where the exponent is unreliable): four orders
      above ``atol``, since the step-size control holds each step's error to the
      tolerance, not to the separation. At ``1e-8`` a mass settling into steady
      sliding, where the steps grow long, gave -0.094 against the analytic -0.1 s-1
      (-0.09999 at ``1e-6``); on the exact flow Benettin's estimate is the same from
      ``d0 = 1e-9`` to ``1e-6``.
    - ``rtol``, ``atol``: tolerances of this solve; default ``1e-10`` in float64
      (``1e-6`` in float32), tighter than the twin test's ``1e-8``.

    Cost: one solve of two copies over ``[0, time]`` at the tighter tolerance (plus
    the nominal solve every selection makes): on 48 points of the paper's section on
    2 CPU cores, 1.8 times the twin test alone by default, 1.3 times at
    ``rtol = atol = 1e-8`` and 1.0 times over the 60 s window (``time = 120``), where
    it does not separate periodic from chaotic points (``benchmarks/indicators.py``,
    ``benchmarks/indicators_results.md``).

    Over the longer record it also finds chaos that sets in after the paper's window:
    on the coarse sections 11 points have ``lambda > 0.01 s-1`` but twin-test
    divergences below ``alpha``; at (0.1, 35, 19.62), (0.1, 40, 19.62) and (3.4, 40,
    19.62) the exact reference confirms that a ``1e-9`` separation grows at 0.05-0.07
    s-1, but exceeds ``1e-6`` only after 150-210 s.
    """

    name: ClassVar[str] = "lyapunov"
    uses_twin: ClassVar[bool] = False
    transient: Any = None
    time: Any = None
    renormalisation: Any = 1.0
    separation: Any = None
    rtol: Any = None
    atol: Any = None

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "LyapunovExponent"
        dt = np.dtype(dtype)
        tr = t_transient if self.transient is None else self.transient
        tr = number(owner, "transient", tr, allow_zero=True)
        te = tr + DEFAULT_LYAPUNOV_DURATION if self.time is None else self.time
        te = number(owner, "time", te)
        if not te > tr:
            raise ValueError(f"{owner}: `time` ({te}) must exceed `transient` ({tr}).")
        ren = number(owner, "renormalisation", self.renormalisation)
        if ren > te - tr:
            raise ValueError(
                f"{owner}: `renormalisation` ({ren}) must not exceed time - transient ({te - tr})."
            )
        sep = DEFAULT_SEPARATION[dt.name] if self.separation is None else self.separation
        sep = number(owner, "separation", sep)
        if sep >= 0.1:
            raise ValueError(f"{owner}: `separation` must be small (< 0.1), got {sep!r}.")
        tol = DEFAULT_LYAPUNOV_TOL[dt.name]
        rtol = number(owner, "rtol", tol if self.rtol is None else self.rtol)
        atol = number(owner, "atol", tol if self.atol is None else self.atol)

        def arr(v):
            return jnp.asarray(v, dtype=dt)

        return LyapunovExponent(
            transient=arr(tr),
            time=arr(te),
            renormalisation=arr(ren),
            separation=arr(sep),
            rtol=arr(rtol),
            atol=arr(atol),
        )

    def config(self):
        return {
            f"lyapunov_{k}": float(getattr(self, k))
            for k in ("transient", "time", "renormalisation", "separation", "rtol", "atol")
        }

    def variables(self):
        return (
            Variable(
                "lyapunov",
                {
                    "long_name": "largest Lyapunov exponent (Benettin, renormalised separation)",
                    "units": "s-1",
                    **failed_attrs("float", "lyapunov_status"),
                },
                per_oscillator=False,
            ),
            status_variable("lyapunov_status", "solver status of the Lyapunov (Benettin) solve"),
        )

    def twin_times(self, protocol):
        return None

    def compute(self, point):
        """``lyapunov`` (NaN where this solve failed) and ``lyapunov_status``."""
        q0 = point.protocol.y0
        direction = jnp.full(q0.shape, 1 / math.sqrt(q0.shape[0]), q0.dtype)
        largs = dataclasses.replace(point.args, t_window=self.transient, t_end=self.time)
        out = solve_copies(
            jnp.stack([q0, q0 + self.separation * direction]),
            largs,
            solver=point.numerics.solver,
            monitor=LyapunovMonitor(self.renormalisation, self.separation),
            rtol=self.rtol,
            atol=self.atol,
            max_steps=point.numerics.max_steps,
        )
        lam = benettin_exponent(out.acc, out.y["q"], self.time, self.separation)
        return {
            "lyapunov": jnp.where(out.status != 0, jnp.nan, lam),
            "lyapunov_status": out.status,
        }
