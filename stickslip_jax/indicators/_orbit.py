"""The phase-aware twin test: the twin's divergence from the nominal *orbit* (our
extension of the paper's method); the distances it uses are in ``_orbit_distances``."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ._base import AbstractIndicator, Variable, flags, integer, number, safe_ratio
from ._orbit_distances import (
    hausdorff_polyline as hausdorff_polyline,
    periodic_divergence as periodic_divergence,
    phase_aligned_divergence as phase_aligned_divergence,
    recurrence_period as recurrence_period,
)

__all__ = ["OrbitTest"]


class OrbitTest(AbstractIndicator):
    r"""Phase-aware twin test: divergence of the twin from the nominal *orbit*.

    **Our extension of the paper's method.** The system is autonomous: after a chaotic
    transient the twin can settle on the nominal's stable limit cycle with a constant
    phase shift, so the paper's time-aligned distance exceeds ``alpha A_i`` although
    the motion in the window is periodic. This test allows for that shift. Both
    trajectories of the twin solve are sampled at ``samples`` uniform times over the
    window ``[t_transient, t_end]`` (default 1201, ``dt = 0.05`` s for the paper's
    window).

    - ``metric="shift"`` (default): the nominal orbit parametrised by time, up to a
      rigid phase shift ``tau``. Two searches, of which the smaller divergence counts:

      * short shifts ``|tau| <= max_shift * (t_end - t_transient)`` (default a tenth
        of the window, 6 s), comparing the twin's middle part of the window,
        ``t in [t_transient + tau_max, t_end - tau_max]``, with the nominal at
        ``t + tau``;
      * when the nominal recurs in the window (:func:`recurrence_period`: it comes back
        within ``period_tolerance * A_i``, default 0.2, after a lag ``P_1`` of at most
        ``max_period`` of the window, default a half), shifts over a whole period,
        ``|tau| <= P_1 / 2`` plus a sample (``P_1``, the first lag within the
        tolerance, comes a little before the period), each compared over the whole
        overlap of the two trajectories (:func:`periodic_divergence`). A twin on the
        nominal's periodic orbit can lie anywhere on it: on the paper's sections such
        twins are shifted by 6-11 s on orbits of period 15-24 s
        (``tests/test_chaos.py``), beyond the short search.

      .. math:: O_i = \min_\tau \max_t |x_i(t + \tau) - \tilde x_i(t)| / A_i,

      one ``tau`` for both oscillators (it minimises :math:`\max_i O_i`), found over
      the sample shifts and refined to a tenth of a sample by linear interpolation.
      A larger ``max_shift`` alone would not do: it shortens the compared sub-window
      and adds candidate shifts, so a chaotic twin aligns by chance more easily (at the
      paper's chaotic point of Fig. 7, ``(v0, T01, T02) = (1.0, 30, 19.62)``,
      ``max_shift = 0.25`` gives ``O = (0.57, 0.40)``, against ``(1.29, 1.23)`` with
      the default, and ``(0.33, 0.24)``, regular, with an earlier solver); the period
      search runs only where the nominal itself is periodic, and keeps three quarters of
      the window or more. ``O_i <= D_i`` up to the sampling (``tau = 0`` is a candidate)
      and the ``1e-3`` preference for small shifts, so the test only removes false
      positives of the twin test: periodic motion with a phase shift gives ``O_i`` near
      0, while for chaotic motion no single shift aligns the twin over the window.
    - ``metric="set"``: the symmetric Hausdorff distance between the two sampled
      orbits as *sets* (polylines) in the ``(x_i, x_i' A_i / V_i)`` plane (``V_i`` the
      nominal's velocity half-range over the window, so the plane is isotropic),
      divided by ``A_i``. Insensitive to the phase, but a chaotic orbit's projection
      fills a band that the twin also fills, so it calls many chaotic points
      regular; and a long-period orbit the window does not close gives false
      positives. Kept for comparison (see the README).

    **Sensitivity.** The test is blind to the phase drift along the orbit, which in a
    weakly chaotic flow is where the twin diverges first, so it needs the *transverse*
    divergence to reach ``alpha A_i`` within the window. On the coarse sections of
    ``benchmarks/indicators.py`` it calls chaotic every point with a Lyapunov exponent
    above 0.08 s-1 (15 of 15) but only 12 of the 29 with 0.01 .. 0.08 s-1; e.g. at
    ``(0.7, 15, 19.62)`` the exact reference gives ``D = (0.89, 0.59)``, a separation
    growing at 0.059 s-1 and a phase-aligned ``O = (0.17, 0.17)``: weak chaos that the
    window shows mostly as a phase drift.

    Outputs ``orbit_divergence`` (``O_i``, per oscillator), ``orbit_chaotic``
    (``O_i > alpha``, the same threshold as the twin test), ``orbit_phase_shift``
    (``tau`` [s], per point; NaN for ``metric="set"``) and ``orbit_period`` (the
    nominal's period ``P`` [s] in the window: its closest return on the lags from
    ``P_1`` on that stay within the tolerance, between samples; NaN where it does not
    recur).

    **Options** (static): ``samples = 1201``, ``max_shift = 0.1``, ``metric``,
    ``max_period = 0.5`` (0 turns the period search off), ``period_tolerance = 0.2``.
    """

    name: ClassVar[str] = "orbit"
    uses_twin: ClassVar[bool] = True
    samples: int = eqx.field(default=1201, static=True)
    max_shift: float = eqx.field(default=0.1, static=True)
    metric: str = eqx.field(default="shift", static=True)
    max_period: float = eqx.field(default=0.5, static=True)
    period_tolerance: float = eqx.field(default=0.2, static=True)

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "OrbitTest"
        samples = integer(owner, "samples", self.samples, 16)
        if self.metric not in ("shift", "set"):
            raise ValueError(f"{owner}: `metric` must be 'shift' or 'set', got {self.metric!r}.")
        ms = number(owner, "max_shift", self.max_shift, allow_zero=True)
        if not ms < 0.5:
            raise ValueError(f"{owner}: `max_shift` must lie in [0, 0.5), got {ms!r}.")
        mp = number(owner, "max_period", self.max_period, allow_zero=True)
        if not mp <= 0.5:
            raise ValueError(f"{owner}: `max_period` must lie in [0, 0.5], got {mp!r}.")
        tol = number(owner, "period_tolerance", self.period_tolerance)
        return OrbitTest(
            samples=samples, max_shift=ms, metric=self.metric, max_period=mp, period_tolerance=tol
        )

    def config(self):
        return {
            "orbit_samples": self.samples,
            "orbit_max_shift": self.max_shift,
            "orbit_metric": self.metric,
            "orbit_max_period": self.max_period,
            "orbit_period_tolerance": self.period_tolerance,
        }

    def variables(self):
        return (
            Variable(
                "orbit_divergence",
                {
                    "long_name": "phase-aware twin divergence min_tau max |x_i(t + tau) - "
                    "x~_i(t)| / A_i",
                    "units": "1",
                },
                per_oscillator=True,
            ),
            Variable(
                "orbit_chaotic",
                {
                    "long_name": "chaotic by the phase-aware twin test (orbit_divergence > alpha)",
                    "units": "1",
                    **flags(("regular", "chaotic")),
                },
                per_oscillator=True,
                kind="flag",
            ),
            Variable(
                "orbit_phase_shift",
                {
                    "long_name": "phase shift tau of the best alignment, x~(t) ~ x(t + tau)",
                    "units": "s",
                },
                per_oscillator=False,
            ),
            Variable(
                "orbit_period",
                {
                    "long_name": "period of the nominal trajectory in the window, its "
                    "closest return (NaN: no return within the tolerance)",
                    "units": "s",
                },
                per_oscillator=False,
            ),
        )

    def twin_times(self, protocol):
        """The sample times of the window."""
        return jnp.linspace(protocol.t_transient, protocol.t_end, self.samples)

    def compute(self, point):
        """The outputs of one point from the twin solve's samples."""
        ys_q = point.twin.ys["q"]
        amplitude = point.amplitude
        window = point.protocol.t_end - point.protocol.t_transient
        dtype = ys_q.dtype
        x = ys_q[:, :, 0::2]
        dt = window / (self.samples - 1)
        max_lag = int(self.max_period * (self.samples - 1))
        if max_lag >= 2:
            period, exact = recurrence_period(
                x[:, 0], amplitude, self.period_tolerance, max_lag, best=True
            )
        else:
            period, exact = jnp.zeros((), jnp.int32), jnp.zeros((), dtype)
        if self.metric == "shift":
            shift_samples = int(self.max_shift * (self.samples - 1))
            div, s = phase_aligned_divergence(x[:, 0], x[:, 1], amplitude, shift_samples)
            if max_lag >= 2:
                # A periodic nominal: the best shift over a whole period (|s| <= P / 2).
                div_p, s_p = periodic_divergence(
                    x[:, 0], x[:, 1], amplitude, period, max_lag // 2 + 1
                )
                # Both are distances to the nominal orbit up to a shift (the short
                # shifts over the middle of the window, the long ones over the whole
                # overlap): the smaller one.
                use = (period > 0) & (period // 2 + 1 > shift_samples)
                use = use & (jnp.max(div_p) < jnp.max(div))
                div, s = jnp.where(use, div_p, div), jnp.where(use, s_p, s)
            tau = s * dt
        else:
            v = ys_q[:, :, 1::2]
            vhalf = 0.5 * (jnp.max(v[:, 0], axis=0) - jnp.min(v[:, 0], axis=0))
            vscale = jnp.where(vhalf > 0, amplitude / jnp.where(vhalf > 0, vhalf, 1), 0)
            hs = []
            for i in range(x.shape[-1]):
                p = jnp.stack([x[:, 0, i], v[:, 0, i] * vscale[i]], axis=-1)
                q = jnp.stack([x[:, 1, i], v[:, 1, i] * vscale[i]], axis=-1)
                hs.append(hausdorff_polyline(p, q))
            div = safe_ratio(jnp.stack(hs), amplitude)
            tau = jnp.asarray(jnp.nan, dtype)
        return {
            "orbit_divergence": div,
            "orbit_chaotic": div > point.protocol.alpha,
            "orbit_phase_shift": jnp.asarray(tau, dtype),
            "orbit_period": jnp.where(period > 0, exact * dt, jnp.nan),
        }
