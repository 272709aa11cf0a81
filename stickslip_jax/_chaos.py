"""More chaos indicators on the same batch: Benettin's largest Lyapunov exponent, a
phase-aware twin test and the 0-1 test for chaos.

They are selected through ``classify_grid(..., indicators=...)`` and computed, like the
paper's twin test, as reductions of ``jax.vmap``-ped diffrax solves of the regularised
system inside the same compiled batch function (no recompilation when their numbers
change, no Python loop over grid points):

- :class:`TwinTest` (``"twin"``): the paper's time-aligned twin test, the default.
- :class:`LyapunovExponent` (``"lyapunov"``): Benettin's method with periodic
  renormalisation of a small separation between two copies integrated jointly on the
  *same non-smooth* (smoothed and projected) flow; data variable ``lyapunov`` [1/s].
- :class:`OrbitTest` (``"orbit"``): our phase-aware extension of the twin test, the
  divergence of the twin from the nominal trajectory's orbit rather than from its state
  at equal times; ``orbit_divergence``, ``orbit_chaotic``, ``orbit_phase_shift``.
- :class:`ZeroOneTest` (``"zero_one"``): Gottwald and Melbourne's 0-1 test on ``x_i``
  sampled at a coarse step; ``zero_one`` (K in [0, 1]).

The generic pieces are reusable on any smooth diffrax ODE: :func:`lyapunov_exponent`
(Benettin on ``y' = f(t, y, args)``), :func:`zero_one_test` (a sampled series) and
:func:`phase_aligned_divergence`.

References: G. Benettin, L. Galgani, A. Giorgilli and J.-M. Strelcyn, Meccanica 15
(1980) 9-30; G. A. Gottwald and I. Melbourne, Proc. R. Soc. A 460 (2004) 603-611 and
SIAM J. Appl. Dyn. Syst. 8 (2009) 129-145 (the correlation method and its
implementation); the twin test of Awrejcewicz, Dzyubak and Grebogi (2005).
"""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Iterable
from typing import Any, ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
from jaxtyping import Array, ArrayLike, Float, PyTree

from ._solve import (
    AbstractMonitor,
    Args,
    NullMonitor,
    SolveOutput,
    invalidate_fsal,
    rk_step,
    solve_copies,
)

__all__ = [
    "INDICATOR_NAMES",
    "AbstractIndicator",
    "LyapunovExponent",
    "LyapunovMonitor",
    "OrbitTest",
    "TwinTest",
    "ZeroOneTest",
    "indicators_config",
    "lyapunov_exponent",
    "phase_aligned_divergence",
    "resolve_indicators",
    "zero_one_test",
]

#: Names of the indicators, in the order they are computed and listed.
INDICATOR_NAMES: tuple[str, ...] = ("twin", "lyapunov", "orbit", "zero_one")

#: Default initial separation of Benettin's method, per dtype.
DEFAULT_SEPARATION: dict[str, float] = {"float64": 1e-8, "float32": 1e-3}
#: Default tolerances of the Benettin solve, per dtype: tighter than the twin test's
#: ``1e-8``, so that the local error of each step stays far below the separation
#: ``d0 = 1e-8``. (Measured over 300 s: the regular points of the paper's Figs. 9-11
#: give ``|lambda| <= 0.004 s-1`` at both ``1e-8`` and ``1e-10``; the chaotic point of
#: Fig. 7 gives 0.064 and 0.039 s-1, finite-time exponents of two trajectories that
#: separate; ``1e-8`` costs 0.75 times as much, see ``benchmarks/indicators.py``.)
DEFAULT_LYAPUNOV_TOL: dict[str, float] = {"float64": 1e-10, "float32": 1e-6}
#: Default accumulation time of the Benettin solve after its transient [s].
DEFAULT_LYAPUNOV_DURATION: float = 300.0


# --------------------------------------------------------------------------------------
# Benettin's method: the renormalisation core shared by the stick-slip and generic
# solvers
# --------------------------------------------------------------------------------------


def benettin_init(t0: ArrayLike, renormalisation: ArrayLike, dtype) -> dict[str, Array]:
    """The accumulator of Benettin's method at the start of a solve.

    ``log_sum``: sum of ``log(d_k / d0)`` since the transient; ``t_ref``: the step end
    at which the accumulation started (NaN before); ``next``: the next renormalisation
    time; ``started``; ``count``: renormalisations accumulated.
    """
    t0 = jnp.asarray(t0, dtype)
    return {
        "log_sum": jnp.zeros((), dtype),
        "t_ref": jnp.asarray(jnp.nan, dtype),
        "next": t0 + jnp.asarray(renormalisation, dtype),
        "started": jnp.zeros((), jnp.bool_),
        "count": jnp.zeros((), jnp.int32),
    }


def _norm(v: Array) -> Array:
    d = jnp.sqrt(jnp.sum(v * v))
    return jnp.maximum(d, jnp.finfo(v.dtype).tiny)


def benettin_renormalise(
    acc: dict[str, Array],
    t1: ArrayLike,
    y: Float[Array, "2 n"],
    renormalisation: ArrayLike,
    separation: ArrayLike,
    transient: ArrayLike,
) -> tuple[dict[str, Array], Float[Array, "2 n"]]:
    """One accepted step end ``t1`` of Benettin's method on nominal ``y[0]``, perturbed
    ``y[1]``.

    When ``t1`` reaches the next renormalisation time, or first reaches ``transient``,
    the separation ``d = |y[1] - y[0]|`` (Euclidean norm of the whole state) is scaled
    back to ``separation`` along its current direction; once the transient is over
    ``log(d / separation)`` is accumulated. The next renormalisation is due
    ``renormalisation`` after ``t1``: renormalisations happen at step ends, and the
    exponent divides by the actual elapsed time.
    """
    dtype = y.dtype
    d0 = jnp.asarray(separation, dtype)
    diff = y[1] - y[0]
    d = _norm(diff)
    start_now = ~acc["started"] & (t1 >= transient)
    due = t1 >= acc["next"]
    renorm = start_now | due
    counted = acc["started"] & due
    new = {
        "log_sum": acc["log_sum"] + jnp.where(counted, jnp.log(d / d0), 0),
        "t_ref": jnp.where(start_now, jnp.asarray(t1, dtype), acc["t_ref"]),
        "next": jnp.where(renorm, t1 + jnp.asarray(renormalisation, dtype), acc["next"]),
        "started": acc["started"] | start_now,
        "count": acc["count"] + counted.astype(jnp.int32),
    }
    scale = jnp.where(renorm, d0 / d, jnp.ones((), dtype))
    return new, jnp.stack([y[0], y[0] + scale * diff])


def benettin_exponent(
    acc: dict[str, Array], y_final: Float[Array, "2 n"], t_end: ArrayLike, separation: ArrayLike
) -> Array:
    """``(sum_k log(d_k / d0) + log(d_end / d0)) / (t_end - t_ref)``, natural log [1/time].

    The last, partial interval up to ``t_end`` is included; NaN if the accumulation never
    started.
    """
    dtype = y_final.dtype
    d = _norm(y_final[1] - y_final[0])
    total = acc["log_sum"] + jnp.log(d / jnp.asarray(separation, dtype))
    elapsed = jnp.asarray(t_end, dtype) - acc["t_ref"]
    ok = acc["started"] & (elapsed > 0)
    return jnp.where(ok, total / jnp.where(ok, elapsed, 1), jnp.nan)


class LyapunovMonitor(AbstractMonitor):
    """Benettin's renormalisation of copy 1 against copy 0 of a stick-slip solve.

    Uses the :meth:`AbstractMonitor.adjust_state` hook: at a step end due for a
    renormalisation it rescales ``q[1] - q[0]`` (all four components) to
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


class _BenettinSolver(diffrax.AbstractAdaptiveSolver):
    """A diffrax solver on a pair ``(2, n)`` that renormalises ``y[1]`` at step ends."""

    solver: diffrax.AbstractAdaptiveSolver
    renormalisation: Float[Array, ""]
    separation: Float[Array, ""]
    transient: Float[Array, ""]

    term_structure: ClassVar = diffrax.AbstractTerm

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    def order(self, terms):
        return self.solver.order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        acc = benettin_init(t0, self.renormalisation, y0.dtype)
        return self.solver.init(terms, t0, t1, y0, args), acc

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner_state, acc = solver_state
        y1, y_error, dense_info, inner_state, result = rk_step(
            self.solver, terms, t0, t1, y0, args, inner_state, made_jump
        )
        acc, y1_new = benettin_renormalise(
            acc, t1, y1, self.renormalisation, self.separation, self.transient
        )
        inner_state = invalidate_fsal(inner_state, jnp.any(y1_new != y1))
        return y1_new, y_error, dense_info, (inner_state, acc), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


def lyapunov_exponent(
    vector_field: Callable[[Any, Array, Any], Array],
    y0: ArrayLike,
    args: PyTree = None,
    *,
    t_transient: ArrayLike,
    t_end: ArrayLike,
    renormalisation: ArrayLike = 1.0,
    separation: ArrayLike = 1e-8,
    direction: ArrayLike | None = None,
    solver: diffrax.AbstractAdaptiveSolver | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 1_000_000,
) -> Array:
    r"""Largest Lyapunov exponent of a smooth ODE ``y' = vector_field(t, y, args)``.

    Benettin's method with the same renormalisation core as the stick-slip indicator
    (:class:`LyapunovExponent`): a nominal and a perturbed copy, ``separation`` apart
    along ``direction`` (default ``(1, ..., 1) / sqrt(n)``), are integrated jointly
    (one step-size sequence, so their truncation errors are correlated) over
    ``[0, t_end]``; at the first step end after every ``renormalisation`` time units the
    separation ``d_k`` is scaled back to ``d0 = separation``; after ``t_transient``

    .. math:: \lambda = \frac{\sum_k \ln(d_k / d_0)}{t_{end} - t_{ref}}

    with ``t_ref`` the first step end at or after ``t_transient`` (the steps are clipped
    to end there) and the last partial interval included. Jittable and vmappable;
    ``y0`` is a 1-D array. Returns a scalar [1/time].

    Example (Lorenz, known value about 0.906):

    >>> import jax.numpy as jnp
    >>> from stickslip_jax import lyapunov_exponent
    >>> def lorenz(t, y, args):
    ...     return jnp.stack([10.0 * (y[1] - y[0]), y[0] * (28.0 - y[2]) - y[1],
    ...                       y[0] * y[1] - 8.0 / 3.0 * y[2]])
    >>> lam = lyapunov_exponent(lorenz, jnp.ones(3), t_transient=10.0, t_end=510.0)
    >>> bool(abs(lam - 0.906) < 0.05)
    True
    """
    y0 = jnp.asarray(y0)
    if y0.ndim != 1:
        raise ValueError(f"`y0` must be a 1-D array, got shape {y0.shape}.")
    static = {"t_transient": t_transient, "t_end": t_end, "renormalisation": renormalisation}
    static = {k: float(v) for k, v in static.items() if isinstance(v, int | float)}
    if (
        "t_transient" in static
        and "t_end" in static
        and not 0 <= static["t_transient"] < static["t_end"]
    ):
        raise ValueError(
            f"need 0 <= t_transient < t_end, got {static['t_transient']} and {static['t_end']}."
        )
    if static.get("renormalisation", 1.0) <= 0:
        raise ValueError(f"`renormalisation` must be positive, got {renormalisation!r}.")
    dtype = y0.dtype
    direction = jnp.ones_like(y0) if direction is None else jnp.asarray(direction, dtype)
    direction = direction / _norm(direction)
    sep = jnp.asarray(separation, dtype)
    pair = jnp.stack([y0, y0 + sep * direction])

    def pair_field(t, y, a):
        return jax.vmap(vector_field, in_axes=(None, 0, None))(t, y, a)

    bsolver = _BenettinSolver(
        diffrax.Tsit5() if solver is None else solver,
        jnp.asarray(renormalisation, dtype),
        sep,
        jnp.asarray(t_transient, dtype),
    )
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=rtol, atol=atol),
        step_ts=jnp.reshape(jnp.asarray(t_transient, dtype), (1,)),
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(pair_field),
        bsolver,
        t0=jnp.zeros((), dtype),
        t1=jnp.asarray(t_end, dtype),
        dt0=None,
        y0=pair,
        args=args,
        saveat=diffrax.SaveAt(t1=True, solver_state=True),
        stepsize_controller=controller,
        max_steps=max_steps,
    )
    _, acc = sol.solver_state
    y_final = jtu.tree_map(lambda a: a[-1], sol.ys)
    return benettin_exponent(acc, y_final, t_end, sep)


# --------------------------------------------------------------------------------------
# 0-1 test
# --------------------------------------------------------------------------------------


def zero_one_test(
    phi: Float[Array, " N"], c: Float[Array, " nc"], ncut: int | None = None
) -> Array:
    r"""Gottwald-Melbourne 0-1 test for chaos of a sampled series, correlation method.

    For each frequency ``c``: the translation variables
    :math:`p_c(n) + i q_c(n) = \sum_{j \le n} \phi_j e^{i j c}`, their mean-square
    displacement :math:`M_c(n) = \langle |z(j + n) - z(j)|^2 \rangle_j` (average over
    the ``N - n`` available ``j``, computed by FFT) for ``n = 1..ncut`` (default
    ``N // 10``), the standard regularisation
    :math:`D_c(n) = M_c(n) - \langle\phi\rangle^2 (1 - \cos nc) / (1 - \cos c)` and
    :math:`K_c = \mathrm{corr}(n, D_c(n))`. Returns the median of :math:`K_c` over
    ``c``, clipped to ``[0, 1]``: near 0 for regular (periodic, quasi-periodic)
    series, near 1 for chaotic ones. Choose ``c`` in ``(pi/5, 4 pi/5)`` (resonances at
    ``c`` near 0 and pi) and a sampling step that does not oversample the flow.
    """
    n = phi.shape[0]
    ncut = max(2, n // 10) if ncut is None else int(ncut)
    if not 2 <= ncut < n:
        raise ValueError(f"`ncut` must lie in [2, N) = [2, {n}), got {ncut}.")
    dtype = phi.dtype
    cdtype = jnp.complex128 if dtype == jnp.float64 else jnp.complex64
    j = jnp.arange(1, n + 1, dtype=dtype)
    mean = jnp.mean(phi)
    lags = jnp.arange(1, ncut + 1)
    lf = lags.astype(dtype)
    counts = (n - lags).astype(dtype)
    xc = lf - jnp.mean(lf)

    def k_of(cc):
        rot = jax.lax.complex(jnp.cos(j * cc), jnp.sin(j * cc)).astype(cdtype)
        z = jnp.cumsum(phi.astype(cdtype) * rot)
        a2 = jnp.real(z * jnp.conj(z))
        f = jnp.fft.fft(z, 2 * n)
        r = jnp.fft.ifft(f * jnp.conj(f))[:n]  # r[m] = sum_j z[j + m] conj(z[j])
        csum = jnp.concatenate([jnp.zeros((1,), dtype), jnp.cumsum(a2)])
        s_tail = csum[-1] - csum[lags]  # sum_{j >= m} |z_j|^2
        s_head = csum[n - lags]  # sum_{j < N - m} |z_j|^2
        msd = (s_tail + s_head - 2 * jnp.real(r[lags])) / counts
        dd = msd - mean * mean * (1 - jnp.cos(lf * cc)) / (1 - jnp.cos(cc))
        yc = dd - jnp.mean(dd)
        den = jnp.sqrt(jnp.sum(xc * xc) * jnp.sum(yc * yc))
        return jnp.where(den > 0, jnp.sum(xc * yc) / jnp.where(den > 0, den, 1), 0)

    return jnp.clip(jnp.median(jax.vmap(k_of)(c)), 0, 1)


def zero_one_frequencies(n_c: int, seed: int, dtype) -> Array:
    """``n_c`` frequencies drawn uniformly in ``(pi/5, 4 pi/5)`` (deterministic)."""
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.uniform(math.pi / 5, 4 * math.pi / 5, n_c), dtype)


# --------------------------------------------------------------------------------------
# Orbit distances
# --------------------------------------------------------------------------------------


def _safe_ratio(num, den):
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1), jnp.where(num > 0, jnp.inf, 0))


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
        return _safe_ratio(jnp.max(jnp.abs(seg - sub), axis=0), scale)

    ks = jnp.arange(2 * S + 1)
    devs = jax.lax.map(dev_at, ks, batch_size=min(16, 2 * S + 1))
    if S == 0:
        return devs[0], jnp.zeros((), nominal.dtype)
    score = jnp.max(devs, axis=1)
    # The integer shifts are only accurate to the sampling error of a one-sample offset
    # (``slack``): of the shifts within it of the best one, the smallest |shift| is the
    # candidate phase (otherwise a multiple of the period that happens to fall closer to
    # the sample grid would be reported). Both it and the best integer shift are refined.
    steps = _safe_ratio(jnp.max(jnp.abs(jnp.diff(nominal, axis=0)), axis=0), scale)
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
        return _safe_ratio(jnp.max(jnp.abs(seg - sub), axis=0), scale)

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


# --------------------------------------------------------------------------------------
# The indicator specifications (options) and their per-point computations
# --------------------------------------------------------------------------------------


def _number(owner: str, name: str, value, *, positive=True, allow_zero=False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{owner}: `{name}` must be a number, got {value!r}.") from e
    ok = math.isfinite(v) and (v > 0 or (allow_zero and v == 0) or not positive)
    if not ok:
        req = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{owner}: `{name}` must be {req} and finite, got {value!r}.")
    return v


def _integer(owner: str, name: str, value, minimum: int) -> int:
    if not (isinstance(value, int | np.integer) and not isinstance(value, bool)):
        raise ValueError(f"{owner}: `{name}` must be an integer, got {value!r}.")
    if value < minimum:
        raise ValueError(f"{owner}: `{name}` must be at least {minimum}, got {value!r}.")
    return int(value)


class AbstractIndicator(eqx.Module):
    """A chaos indicator: its options, and how to pack them for a compiled batch.

    Float options become traced arrays when the indicator is resolved against a
    protocol (changing them never recompiles); integer and string options are static.
    """

    name: ClassVar[str]

    @abc.abstractmethod
    def resolve(self, *, t_transient: float, t_end: float, dtype: np.dtype) -> AbstractIndicator:
        """Check the options and fill the defaults; floats as arrays of ``dtype``."""

    @abc.abstractmethod
    def config(self) -> dict[str, object]:
        """The options as netCDF/JSON-safe values (keys prefixed with the name)."""


class TwinTest(AbstractIndicator):
    """The paper's twin-trajectory test (eq. (6)); no options of its own.

    Outputs ``divergence`` ``D_i = max_t |x_i(t) - x~_i(t)| / A_i`` over the window,
    ``chaotic`` (``D_i > alpha``) and ``hyperchaotic``; see
    :func:`~stickslip_jax.classify_grid`. Transient chaos counts as chaotic, as does a
    twin that settles on the nominal's limit cycle with a phase shift.
    """

    name: ClassVar[str] = "twin"

    def resolve(self, *, t_transient, t_end, dtype):
        return self

    def config(self):
        return {}


class LyapunovExponent(AbstractIndicator):
    r"""Largest Lyapunov exponent by Benettin's method on the non-smooth flow.

    A nominal copy from ``y0`` and a perturbed copy ``separation * (1, 1, 1, 1) / 2``
    away (in ``(x1, x1', x2, x2')``, m and m/s) are integrated *jointly* (one solve of
    ``C = 2`` copies, one step-size sequence) on the same regularised system as the
    twin test: smoothed friction plus the sticking projection applied to each copy
    after every step. At the first step end after every ``renormalisation`` seconds
    (and at ``transient``, where a step ends) the separation ``d_k`` is rescaled back to
    ``separation`` along its current direction; after ``transient``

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
      s-1, overlapping the 0.029 s-1 of the chaotic point of Fig. 7; over 300 s they
      give 0 .. 0.004 s-1 and Fig. 7 0.039 s-1 (over 1000 s: 0.0003 and 0.051 s-1).
      Cost is linear in ``time``.
    - ``renormalisation``: period of the renormalisation [s]; default 1 s (a third
      of a typical oscillation; growth factors stay below ``e`` for ``lambda < 1``).
    - ``separation``: initial and renormalised separation ``d0``; default ``1e-8``
      in float64 (``1e-3`` in float32, where the exponent is unreliable).
    - ``rtol``, ``atol``: tolerances of this solve; default ``1e-10`` in float64
      (``1e-6`` in float32), tighter than the twin test's ``1e-8``.

    Cost: one solve of two copies over ``[0, time]`` at the tighter tolerance (plus
    the nominal solve every selection makes): on 48 points of the paper's section on
    2 CPU cores, 3.2 times the twin test alone by default, 2.4 times at
    ``rtol = atol = 1e-8`` and 1.4 times over the 60 s window (``time = 120``), where
    it does not separate periodic from chaotic points (see ``benchmarks/indicators.py``).

    Over the longer record it also finds chaos that sets in after the paper's window:
    on the coarse sections 13 points have ``lambda > 0.01 s-1`` but twin-test
    divergences below ``alpha``; at (0.1, 35, 19.62), (0.1, 40, 19.62) and (3.4, 40,
    19.62) the exact reference confirms that a ``1e-9`` separation grows at 0.05-0.07
    s-1, but exceeds ``1e-6`` only after 150-210 s.
    """

    name: ClassVar[str] = "lyapunov"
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
        tr = _number(owner, "transient", tr, allow_zero=True)
        te = tr + DEFAULT_LYAPUNOV_DURATION if self.time is None else self.time
        te = _number(owner, "time", te)
        if not te > tr:
            raise ValueError(f"{owner}: `time` ({te}) must exceed `transient` ({tr}).")
        ren = _number(owner, "renormalisation", self.renormalisation)
        if ren > te - tr:
            raise ValueError(
                f"{owner}: `renormalisation` ({ren}) must not exceed time - transient ({te - tr})."
            )
        sep = DEFAULT_SEPARATION[dt.name] if self.separation is None else self.separation
        sep = _number(owner, "separation", sep)
        if sep >= 0.1:
            raise ValueError(f"{owner}: `separation` must be small (< 0.1), got {sep!r}.")
        tol = DEFAULT_LYAPUNOV_TOL[dt.name]
        rtol = _number(owner, "rtol", tol if self.rtol is None else self.rtol)
        atol = _number(owner, "atol", tol if self.atol is None else self.atol)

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

    def compute(self, q0: Array, args: Args, numerics) -> tuple[dict[str, Array], SolveOutput]:
        """``{"lyapunov": lambda}`` of one point and its solve."""
        dtype = q0.dtype
        largs = Args(params=args.params, band=args.band, t_window=self.transient, t_end=self.time)
        pair = jnp.stack([q0, q0 + self.separation * jnp.full((4,), 0.5, dtype)])
        out = solve_copies(
            pair,
            largs,
            solver=numerics.solver,
            monitor=LyapunovMonitor(self.renormalisation, self.separation),
            rtol=self.rtol,
            atol=self.atol,
            max_steps=numerics.max_steps,
            escape_radius=numerics.escape_radius,
        )
        lam = benettin_exponent(out.acc, out.y["q"], self.time, self.separation)
        return {"lyapunov": lam}, out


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
      rigid phase shift ``tau``, ``|tau| <= max_shift * (t_end - t_transient)``
      (default a tenth of the window, 6 s). A phase is only defined modulo the period,
      so ``max_shift`` need only cover half the longest period expected (6 s covers
      periods up to 12 s; the paper's oscillations have 2-4 s); a larger one shortens
      the compared sub-window and adds candidate shifts, so a chaotic twin aligns by
      chance more easily (at the paper's chaotic point of Fig. 7, ``(v0, T01, T02) =
      (1.0, 30, 19.62)``, ``max_shift = 0.25`` gives ``O = (0.33, 0.24)``, regular,
      against ``(1.29, 1.29)`` with the default). The twin's middle part of the window,
      ``t in [t_transient + tau_max, t_end - tau_max]``, is compared with the nominal
      at ``t + tau``:

      .. math:: O_i = \min_\tau \max_t |x_i(t + \tau) - \tilde x_i(t)| / A_i,

      one ``tau`` for both oscillators (it minimises :math:`\max_i O_i`), found over
      the sample shifts and refined to a tenth of a sample by linear interpolation.
      ``O_i <= D_i`` up to the sampling (``tau = 0`` is a candidate over a
      sub-window) and the ``1e-3`` preference for small shifts, so the test only
      removes false positives of the twin test: periodic motion with a phase shift
      gives ``O_i`` near 0, while for chaotic motion no single shift aligns the twin
      over the window.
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
    (``O_i > alpha``, the same threshold as the twin test) and ``orbit_phase_shift``
    (``tau`` [s], per point; NaN for ``metric="set"``).
    """

    name: ClassVar[str] = "orbit"
    samples: int = eqx.field(default=1201, static=True)
    max_shift: float = eqx.field(default=0.1, static=True)
    metric: str = eqx.field(default="shift", static=True)

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "OrbitTest"
        samples = _integer(owner, "samples", self.samples, 16)
        if self.metric not in ("shift", "set"):
            raise ValueError(f"{owner}: `metric` must be 'shift' or 'set', got {self.metric!r}.")
        ms = _number(owner, "max_shift", self.max_shift, allow_zero=True)
        if not ms < 0.5:
            raise ValueError(f"{owner}: `max_shift` must lie in [0, 0.5), got {ms!r}.")
        return OrbitTest(samples=samples, max_shift=ms, metric=self.metric)

    def config(self):
        return {
            "orbit_samples": self.samples,
            "orbit_max_shift": self.max_shift,
            "orbit_metric": self.metric,
        }

    def times(self, t_transient: Array, t_end: Array) -> Array:
        """The sample times of the window."""
        return jnp.linspace(t_transient, t_end, self.samples)

    def compute(
        self, ys_q: Float[Array, "n 2 4"], amplitude: Float[Array, 2], alpha: Array, window: Array
    ) -> dict[str, Array]:
        """The outputs of one point from the twin solve's samples."""
        dtype = ys_q.dtype
        x = ys_q[:, :, 0::2]
        if self.metric == "shift":
            shift_samples = int(self.max_shift * (self.samples - 1))
            div, s = phase_aligned_divergence(x[:, 0], x[:, 1], amplitude, shift_samples)
            tau = s * window / (self.samples - 1)
        else:
            v = ys_q[:, :, 1::2]
            vhalf = 0.5 * (jnp.max(v[:, 0], axis=0) - jnp.min(v[:, 0], axis=0))
            vscale = jnp.where(vhalf > 0, amplitude / jnp.where(vhalf > 0, vhalf, 1), 0)
            hs = []
            for i in range(2):
                p = jnp.stack([x[:, 0, i], v[:, 0, i] * vscale[i]], axis=-1)
                q = jnp.stack([x[:, 1, i], v[:, 1, i] * vscale[i]], axis=-1)
                hs.append(hausdorff_polyline(p, q))
            div = _safe_ratio(jnp.stack(hs), amplitude)
            tau = jnp.asarray(jnp.nan, dtype)
        return {
            "orbit_divergence": div,
            "orbit_chaotic": div > alpha,
            "orbit_phase_shift": jnp.asarray(tau, dtype),
        }


class ZeroOneTest(AbstractIndicator):
    r"""Gottwald-Melbourne 0-1 test for chaos on ``x_i`` sampled at a coarse step.

    A separate solve of the nominal trajectory from ``y0`` is sampled at
    ``t_k = transient + k * sampling_step``, ``k = 0 .. samples - 1``; the observable
    is ``phi_k = x_i(t_k)``, per oscillator; ``K_i`` is the median over ``n_c``
    frequencies ``c`` in ``(pi/5, 4 pi/5)`` (fixed by ``seed``) of the correlation
    method (see :func:`zero_one_test`). Data variable ``zero_one`` (per oscillator,
    K in [0, 1]; regular near 0, chaotic near 1).

    **The sampling step matters.** The test assumes that the samples decorrelate:
    sampling a continuous flow much faster than its oscillations makes ``phi`` look
    smooth and gives ``K`` near 0 even for chaos (a step of 0.25 s, 4000 samples,
    gives ``K = 0.04 .. 0.26`` at three points of the section T02 = 19.62 with
    ``lambda = 0.12 .. 0.15 s-1``, where the default gives 0.89 .. 0.99). The default step
    of 2 s is of the order of the oscillation period (``2 pi / omega``, 2-4 s here):
    with it ``K < 0.15`` at the paper's regular points of Figs. 9-11, and at the 15
    points of the coarse sections with ``lambda > 0.08 s-1`` the larger ``K_i`` is
    0.70 .. 0.99 (above 0.89 at 14). The test also needs a long record:
    the default 500 samples span 1000 s after the transient, far beyond the paper's
    60 s window (which sampled at 2 s gives 30 samples, too few). The verdict is about
    that record, so transient chaos that dies out within it counts as regular.

    **Known false positives.** A periodic orbit whose period is long compared with the
    lag range ``ncut * sampling_step`` (100 s by default), or whose sampled sequence
    aliases to a slow drift, looks like diffusion and gets ``K`` near 1. On the coarse
    sections of ``benchmarks/indicators.py`` (154 points each) the 0-1 test alone calls
    4 (T02 = 19.62) and 17 (T01 = 29.43) points chaotic that the twin, orbit and
    Lyapunov indicators all call regular, mostly at slow belt speeds (``v0 = 0.1``,
    stick phases over 5 s) and at ``v0 = 1.3 .. 1.9``; at two of them, (0.1, 29.43, 45)
    (``K = 0.98``) and (1.6, 29.43, 30) (``K = 0.79``), the exact event-driven
    reference shows that a ``1e-9`` separation does not grow over 420 s. Use it as a
    cross-check of the other indicators rather than alone.

    **Options:** ``samples`` (static, default 500), ``sampling_step`` [s] (default 2),
    ``transient`` [s] (default the protocol's ``t_transient``), ``n_c`` (static, default
    100), ``seed`` (static, default 0).
    """

    name: ClassVar[str] = "zero_one"
    samples: int = eqx.field(default=500, static=True)
    sampling_step: Any = 2.0
    transient: Any = None
    n_c: int = eqx.field(default=100, static=True)
    seed: int = eqx.field(default=0, static=True)

    def resolve(self, *, t_transient, t_end, dtype):
        owner = "ZeroOneTest"
        samples = _integer(owner, "samples", self.samples, 50)
        n_c = _integer(owner, "n_c", self.n_c, 1)
        seed = _integer(owner, "seed", self.seed, 0)
        step = _number(owner, "sampling_step", self.sampling_step)
        tr = t_transient if self.transient is None else self.transient
        tr = _number(owner, "transient", tr, allow_zero=True)
        dt = np.dtype(dtype)
        return ZeroOneTest(
            samples=samples,
            sampling_step=jnp.asarray(step, dt),
            transient=jnp.asarray(tr, dt),
            n_c=n_c,
            seed=seed,
        )

    def config(self):
        return {
            "zero_one_samples": self.samples,
            "zero_one_sampling_step": float(self.sampling_step),
            "zero_one_transient": float(self.transient),
            "zero_one_n_c": self.n_c,
            "zero_one_seed": self.seed,
        }

    def compute(self, q0: Array, args: Args, numerics) -> tuple[dict[str, Array], SolveOutput]:
        """``{"zero_one": K}`` of one point and its solve."""
        dtype = q0.dtype
        ts = self.transient + self.sampling_step * jnp.arange(self.samples, dtype=dtype)
        zargs = Args(params=args.params, band=args.band, t_window=self.transient, t_end=ts[-1])
        out = solve_copies(
            q0[None],
            zargs,
            solver=numerics.solver,
            monitor=NullMonitor(),
            rtol=numerics.rtol,
            atol=numerics.atol,
            max_steps=numerics.max_steps,
            escape_radius=numerics.escape_radius,
            ts=ts,
        )
        x = out.ys["q"][:, 0, 0::2]
        cs = zero_one_frequencies(self.n_c, self.seed, dtype)
        k = jax.vmap(lambda phi: zero_one_test(phi, cs), in_axes=1)(x)
        return {"zero_one": k}, out


_CLASSES: dict[str, type[AbstractIndicator]] = {
    "twin": TwinTest,
    "lyapunov": LyapunovExponent,
    "orbit": OrbitTest,
    "zero_one": ZeroOneTest,
}


def resolve_indicators(
    indicators: str | AbstractIndicator | Iterable[str | AbstractIndicator],
    *,
    t_transient: float,
    t_end: float,
    dtype,
) -> tuple[AbstractIndicator, ...]:
    """Check ``indicators`` (names or indicator instances) and fill their defaults.

    Returns the resolved indicators in the order of ``INDICATOR_NAMES``. Raises a
    ``ValueError`` naming unknown or repeated indicators, or an invalid option.
    """
    if isinstance(indicators, str | AbstractIndicator):
        indicators = (indicators,)
    try:
        items = tuple(indicators)
    except TypeError as e:
        raise ValueError(
            f"`indicators` must be a sequence of names from {INDICATOR_NAMES} or "
            f"indicator instances, got {indicators!r}."
        ) from e
    if not items:
        raise ValueError(f"`indicators` must name at least one of {INDICATOR_NAMES}.")
    unknown: list[str] = []
    found: dict[str, AbstractIndicator] = {}
    for item in items:
        if isinstance(item, str) and item in _CLASSES:
            item = _CLASSES[item]()
        elif not isinstance(item, AbstractIndicator):
            unknown.append(repr(item))
            continue
        if item.name in found:
            raise ValueError(f"`indicators` names {item.name!r} more than once.")
        found[item.name] = item.resolve(t_transient=t_transient, t_end=t_end, dtype=dtype)
    if unknown:
        raise ValueError(
            f"unknown indicator(s) {', '.join(unknown)} in `indicators`; valid names: "
            f"{', '.join(INDICATOR_NAMES)} (or instances of TwinTest, LyapunovExponent, "
            "OrbitTest, ZeroOneTest)."
        )
    return tuple(found[n] for n in INDICATOR_NAMES if n in found)


def indicators_config(indicators: tuple[AbstractIndicator, ...]) -> dict[str, object]:
    """The indicators and their options as netCDF/JSON-safe configuration entries."""
    config: dict[str, object] = {"indicators": ",".join(ind.name for ind in indicators)}
    for ind in indicators:
        config.update(ind.config())
    return config


def find_indicator(indicators: tuple[AbstractIndicator, ...], name: str):
    """The indicator called ``name`` among ``indicators``, or ``None``."""
    for ind in indicators:
        if ind.name == name:
            return ind
    return None
