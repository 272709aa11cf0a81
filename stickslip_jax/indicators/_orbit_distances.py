"""The orbit distances of the phase-aware twin test (:class:`~._orbit.OrbitTest`): the
best time-shifted divergence, over a short shift or a whole period, the first recurrence
and period of a sampled trajectory, and the Hausdorff distance of two sampled orbits."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._base import safe_ratio

__all__ = [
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
