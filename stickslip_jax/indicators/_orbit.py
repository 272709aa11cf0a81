"""The phase-aware twin test: the twin's divergence from the nominal *orbit* (our
extension of the paper's method), and the orbit distances it uses."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._base import AbstractIndicator, Variable, flags, integer, number, safe_ratio

__all__ = [
    "OrbitTest",
    "hausdorff_polyline",
    "periodic_divergence",
    "phase_aligned_divergence",
    "recurrence_period",
]


#: Tolerance on ``max_i D_i`` within which the alignment with the smallest ``|shift|``
#: is preferred to the best one (so that of near-equal alignments, e.g. multiples of the
#: period, the smallest shift is reported); changes ``O_i`` by at most this much.
_TIE_BREAK = 1e-3


def phase_aligned_divergence(
    nominal: Float[Array, "n k"],
    twin: Float[Array, "n k"],
    scale: Float[Array, " k"],
    max_shift: int,
    refine: int = 10,
) -> tuple[Array, Array]:
    r"""Twin divergence after the best rigid phase (time) shift.

    ``nominal`` and ``twin`` are sampled on the same uniform grid of ``n`` times;
    ``max_shift`` (static) is the largest shift in samples. The twin's middle part
    ``j = S .. n - S - 1`` (``S = max_shift``) is compared with the nominal shifted by
    ``s`` samples, ``|s| <= S``:

    .. math:: D_i(s) = \max_j |x_i(j + s) - \tilde x_i(j)| / \mathrm{scale}_i,

    the shift minimising :math:`\max_i D_i(s)` (one shift for all components: the
    system is autonomous, a phase shift is a time shift of the whole state) is found
    over the integer shifts and refined to ``1 / refine`` of a sample by linear
    interpolation of the nominal samples. Of near-equal alignments (multiples of a
    period) the smallest ``|s|`` wins: the integer shift with the smallest ``|s|``
    among those within half a sample step of the best one is refined too, and kept
    when its refined ``max_i D_i`` is within ``1e-3`` of the best refined one. Returns
    ``(D(s*), s*)`` (``s*`` in samples, ``twin(t) ~ nominal(t + s* dt)``).
    """
    n = nominal.shape[0]
    S = int(max_shift)
    if not 0 <= 2 * S < n - 1:
        raise ValueError(f"`max_shift` must lie in [0, (n - 1) / 2), got {S} for n = {n}.")
    n_sub = n - 2 * S
    sub = twin[S : S + n_sub]

    def dev_at(k):
        seg = jax.lax.dynamic_slice_in_dim(nominal, k, n_sub, 0)
        return safe_ratio(jnp.max(jnp.abs(seg - sub), axis=0), scale)

    ks = jnp.arange(2 * S + 1)
    devs = jax.lax.map(dev_at, ks, batch_size=min(16, 2 * S + 1))
    if S == 0:
        return devs[0], jnp.zeros((), nominal.dtype)
    score = jnp.max(devs, axis=1)
    # The integer shifts are only accurate to the sampling error of a one-sample offset
    # (``slack``): of the shifts within it of the best one, the smallest |shift| is the
    # candidate phase (otherwise a multiple of the period that happens to fall closer to
    # the sample grid would be reported). Both it and the best integer shift are refined.
    steps = safe_ratio(jnp.max(jnp.abs(jnp.diff(nominal, axis=0)), axis=0), scale)
    slack = 0.5 * jnp.max(steps)
    k_best = jnp.argmin(score)
    near = score <= score[k_best] + slack
    k_small = jnp.argmin(jnp.where(near, jnp.abs(ks - S), 2 * S + 1))

    frac = jnp.linspace(-1.0, 1.0, 2 * refine + 1, dtype=nominal.dtype)

    def dev_frac(p):
        lo = jnp.minimum(jnp.floor(p).astype(jnp.int32), 2 * S - 1)
        w = p - lo.astype(p.dtype)
        a = jax.lax.dynamic_slice_in_dim(nominal, lo, n_sub, 0)
        b = jax.lax.dynamic_slice_in_dim(nominal, lo + 1, n_sub, 0)
        seg = (1 - w) * a + w * b
        return safe_ratio(jnp.max(jnp.abs(seg - sub), axis=0), scale)

    def refined(k):
        pos = jnp.clip(k.astype(nominal.dtype) + frac, 0, 2 * S)
        fdevs = jax.vmap(dev_frac)(pos)
        i = jnp.argmin(jnp.max(fdevs, axis=1))
        return fdevs[i], pos[i] - S

    dev_b, s_b = refined(k_best)
    dev_s, s_s = refined(k_small)
    # Of (near) equal alignments, e.g. multiples of the period, the smallest shift wins.
    small = jnp.max(dev_s) <= jnp.max(dev_b) + _TIE_BREAK
    return jnp.where(small, dev_s, dev_b), jnp.where(small, s_s, s_b)


def periodic_divergence(
    nominal: Float[Array, "n k"],
    twin: Float[Array, "n k"],
    scale: Float[Array, " k"],
    period: Array,
    max_shift: int,
    refine: int = 10,
) -> tuple[Array, Array]:
    r"""Twin divergence after the best time shift over one period of the nominal.

    Like :func:`phase_aligned_divergence`, but for a nominal that recurs with
    ``period`` samples (traced, see :func:`recurrence_period`): the candidate shifts are
    ``|s| <= period / 2 + 1`` (at most ``max_shift``, static), which covers every phase
    of a periodic orbit, and each shift is compared over the whole overlap of the two
    trajectories, ``n - |s|`` samples (at least three quarters of the window for a
    period up to half of it), not over a common middle part. The best integer shift is
    refined to ``1 / refine`` of a sample by linear interpolation. Returns
    ``(D(s*), s*)`` in samples, ``twin(t) ~ nominal(t + s* dt)``.
    """
    n, k = nominal.shape
    S = int(max_shift)
    pad = jnp.full((S + 2, k), jnp.nan, nominal.dtype)
    padded = jnp.concatenate([pad, nominal, pad])  # nominal[j] at padded[j + S + 2]
    limit = (period // 2 + 1).astype(nominal.dtype)

    def dev_at(p):
        lo = jnp.floor(p).astype(jnp.int32)
        w = p - lo.astype(p.dtype)
        a = jax.lax.dynamic_slice_in_dim(padded, lo + S + 2, n, 0)
        b = jax.lax.dynamic_slice_in_dim(padded, lo + S + 3, n, 0)
        seg = (1 - w) * a + w * b
        diff = jnp.where(jnp.isfinite(seg), jnp.abs(seg - twin), 0)
        return safe_ratio(jnp.max(diff, axis=0), scale)

    shifts = jnp.arange(-S, S + 1).astype(nominal.dtype)
    devs = jax.lax.map(dev_at, shifts, batch_size=min(16, 2 * S + 1))
    score = jnp.where(jnp.abs(shifts) <= limit, jnp.max(devs, axis=1), jnp.inf)
    best = shifts[jnp.argmin(score)]
    frac = jnp.linspace(-1.0, 1.0, 2 * refine + 1, dtype=nominal.dtype)
    pos = jnp.clip(best + frac, -limit, limit)
    fdevs = jax.vmap(dev_at)(pos)
    i = jnp.argmin(jnp.max(fdevs, axis=1))
    return fdevs[i], pos[i]


def recurrence_period(
    x: Float[Array, "n k"], scale: Float[Array, " k"], tolerance, max_lag: int, *, best=False
):
    r"""The first recurrence of a sampled trajectory: its period in samples, or 0.

    With :math:`r(L) = \max_{j, i} |x_i(j + L) - x_i(j)| / \mathrm{scale}_i` over the
    overlap of the trajectory with itself shifted by ``L`` samples, the period is the
    smallest ``L <= max_lag`` (static) with ``r(L) <= tolerance`` after the first ``L``
    with ``r(L) > 0.5`` (so that a short lag, where the trajectory has hardly moved, is
    not taken for a return). 0 when the trajectory does not recur within ``tolerance``
    (chaotic, quasi-periodic, a transient, or a period above ``max_lag``).

    That lag comes *before* the period (tolerance 0.2: 8.733 s for a sine of period
    8.976 s sampled every 0.067 s). ``best=True`` returns ``(first, period)``: ``period``
    is the lag (fractional) of the smallest ``r`` on the run of lags within
    ``tolerance`` from ``first`` on, refined as the vertex of a V.
    """
    n = x.shape[0]
    padded = jnp.concatenate([x, jnp.zeros((max_lag, x.shape[1]), x.dtype)])
    index = jnp.arange(n)

    def r_at(lag):
        seg = jax.lax.dynamic_slice_in_dim(padded, lag, n, 0)
        diff = jnp.where((index < n - lag)[:, None], jnp.abs(seg - x), 0)
        return jnp.max(safe_ratio(jnp.max(diff, axis=0), scale))

    lags = jnp.arange(1, max_lag + 1)
    r = jax.lax.map(r_at, lags, batch_size=min(32, max_lag))
    away = jnp.cumsum(r > 0.5) > 0  # the trajectory has left its starting neighbourhood
    back = away & (r <= tolerance)
    found, k0 = jnp.any(back), jnp.argmax(back)
    first = jnp.where(found, lags[k0], 0)
    if not best:
        return first
    after = jnp.arange(max_lag) >= k0
    k = jnp.argmin(jnp.where(back & after & (jnp.cumsum(after & ~back) == 0), r, jnp.inf))
    lo, hi = r[jnp.maximum(k - 1, 0)], r[jnp.minimum(k + 1, max_lag - 1)]
    rise = jnp.maximum(lo, hi) - r[k]  # r = s |L - P| near P: the V's vertex
    ok = (k > 0) & (k < max_lag - 1) & (rise > 0)
    offset = jnp.where(ok, 0.5 * (lo - hi) / jnp.where(ok, rise, 1), 0).astype(x.dtype)
    return first, jnp.where(found, lags[k].astype(x.dtype) + offset, 0)


def _points_to_polyline(points, line, block: int):
    """Distance of each point of ``points`` (m, k) to the polyline ``line`` (n, k)."""
    a = line[:-1]
    ab = line[1:] - a
    ab2 = jnp.sum(ab * ab, axis=-1)
    safe = jnp.where(ab2 > 0, ab2, 1)
    m = points.shape[0]
    nb = -(-m // block)
    pad = nb * block - m
    pts = jnp.concatenate([points, jnp.repeat(points[-1:], pad, axis=0)]) if pad else points
    pts = pts.reshape(nb, block, points.shape[1])

    def one(blk):
        ap = blk[:, None, :] - a[None, :, :]
        s = jnp.clip(jnp.sum(ap * ab[None], axis=-1) / safe[None], 0, 1)
        r = ap - s[..., None] * ab[None]
        return jnp.min(jnp.sum(r * r, axis=-1), axis=1)

    return jnp.sqrt(jax.lax.map(one, pts).reshape(-1)[:m])


def hausdorff_polyline(p: Float[Array, "n k"], q: Float[Array, "m k"], block: int = 16) -> Array:
    """Symmetric Hausdorff distance between the polylines ``p`` and ``q``.

    Point-to-segment distances, computed in blocks of ``block`` points (memory
    ``O(block * n)``).
    """
    return jnp.maximum(
        jnp.max(_points_to_polyline(q, p, block)), jnp.max(_points_to_polyline(p, q, block))
    )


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
