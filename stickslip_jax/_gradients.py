r"""Differentiable characteristic amplitudes ``A_i`` and sensitivity maps.

The classification (:func:`~stickslip_jax.classify_grid`) integrates a smoothed system
*plus a sticking projection* (``_solve.ProjectedSolver``): the projection switches a
mass discretely between slip and stick, so differentiating through it is wrong (the
derivative of the switch is zero almost everywhere and ill-defined at the switch; a
naive ``jax.grad`` gives values like ``1e10`` or NaN where finite differences give
``0.24``). This module differentiates a different, *smooth* model instead.

**Method: Filippov regularisation without projection.** ``sign(w)`` in the friction law
of equation (1) of Awrejcewicz, Dzyubak & Grebogi (2005) is replaced by a smooth
function of width ``smoothing = eps`` [m/s]::

    T_i(w) = T0i tanh(w / eps) - a_i w + b_i w^3,   a_i = 3 T0i / (4 v*_i),
                                                     b_i = T0i / (4 v*_i^3)

a C-infinity vector field whose solutions converge to the non-smooth (Filippov)
solution as ``eps -> 0``: a stuck mass creeps with ``w_i ~ eps artanh(-F_i / T0i)`` on a
slow manifold that attracts at the rate ``T0i / (m_i eps)`` and is left where
``|F_i|`` reaches ``~T0i`` (break-away). The sensitivities of this smooth system are
the ordinary variational equations; as ``eps -> 0`` they pick up, on the fast time
scale of the layer, the jumps (saltation) of the non-smooth system's sensitivities at
stick onset and break-away. We rely on the resulting convergence of the derivative and
measure it (on the paper's regular points
of Figures 9, 10 and 11a: relative error of ``dA_i/d(v0, T01, T02)`` against central
finite differences of the exact event-driven solution below 0.3 % at the defaults;
the value error is ``O(eps)``, ``2e-5`` relative at the default ``eps = 1e-5``).
``tanh`` is exact to ``exp(-2|w|/eps)`` outside the layer (an algebraic
``w / sqrt(w^2 + eps^2)`` would leave an ``eps^2 / w^2`` error on the whole slip phase).

The sticking layer is stiff (``d T_i / d w ~ T0i / eps``, i.e. eigenvalues of order
``T0i / (m_i eps) ~ 1e6 s^-1`` at the defaults), so the solver is implicit:
``diffrax.Kvaerno5`` (L-stable ESDIRK) with a full Newton root finder
(``optimistix.Newton``, rtol ``1e-3``, atol ``1e-6``; with diffrax's default chord
iteration more steps are rejected than accepted in the layer, about ten times as many
steps in all at Figure 9) and a ``PIDController`` on
``rtol = atol = 1e-10``. The tolerance matters for the *derivative*: at ``1e-8`` the
value is as good as at ``1e-10`` (``2e-5``, set by ``eps``) but the sensitivities
through the layer carry errors of several percent (48 % on the smallest component,
``dA_2/dT02 = -4.3e-4`` at Figure 9); at ``1e-9``: 1.1 %; at ``1e-10``: below 0.3 %.

**Convergence in eps** (``Kvaerno5``, ``rtol = 1e-10``; largest relative errors over
the three regular points against the exact solution, amplitudes ``A_i`` and, against
its central finite differences, ``dA_i/d(v0, T01, T02)``; ``benchmarks/gradients.py
--accuracy``): ``eps = 1e-3``: 1.6e-3 and 21 %; ``1e-4``: 1.8e-4 and 2.6 %; ``1e-5``
(default): 2.1e-5 and 0.29 % (Figure 10, ``dA_1/dv0``; Figures 9 and 11a: 0.01 %);
``1e-6``: 2.4e-6 and 0.11 %. The error is ``O(eps / T0i)`` (a weak friction, ``T01 = 0.5``
in Figure 10, converges last): at ``eps = 1e-3, 1e-4, 1e-5, 1e-6`` Figure 10's
``dA_1/dv0`` is off by 21 %, 2.5 %, 0.25 %, 0.07 %.

**Amplitude.** ``A_i = (max x_i - min x_i) / 2`` over ``[t_transient, t_end]``. The
trajectory ``(x_i, x_i')`` is saved every ``dt_sample`` over the window; the extremum is
located by the largest (smallest) sample and refined on the cubic Hermite interpolant of
the bracketing interval (positions and velocities at both ends, error ``O(dt^4)``). The
location ``s*`` of the refined extremum is held fixed under differentiation
(``stop_gradient``): by the envelope theorem (``dx_i/dt = 0`` there) the derivative is
the sensitivity ``dx_i/dp`` at the extremum, interpolated in the same way, which is the
exact derivative of ``A_i``. This matters: the sensitivities of a periodic orbit grow
secularly (the phase drifts with a parameter, ``dx/dp ~ t dphase/dp x'(t)``), and a
cruder refinement (a parabola through three samples) leaves errors of tens of percent at
``dt = 0.01``.

*Ties / switches of the extremum.* When two local maxima (e.g. successive periods) are
equally high, ``A_i`` is only one-sidedly differentiable; the derivative returned is the
one of the sampled argmax (the first of equal samples), i.e. one element of the Clarke
subdifferential (a *subgradient*), and it jumps where the argmax switches. On a periodic
orbit after the transient all maxima have the same value *and* the same derivative (the
phase drift does not enter at ``x_i' = 0``), so the choice is immaterial there. An
extremum on the window boundary gives the one-sided derivative ``dx_i(t)/dp`` at it.

*Smooth variant* (``measure="softmax"``): ``max`` is replaced by
``tau log(mean_j exp(x_ij / tau))`` over the samples (``tau = softness`` [m]), which is
differentiable everywhere (it averages over near-ties) but biased low by up to
``tau log(N)`` for an isolated peak; use it as a surrogate objective for optimisation,
not as the amplitude.

**Chaotic points.** On a chaotic attractor the finite-time window maximum depends
discontinuously (on a fine scale) on the parameters and its derivative grows
exponentially with ``t_end``; the returned derivative is then finite but not
meaningful. :func:`sensitivity_map` flags such points from the classification.

**Adjoint.** ``adjoint="reverse"`` (default) uses ``diffrax.RecursiveCheckpointAdjoint``:
discretise-then-optimise reverse mode through the solver, exact derivative of the
numerical solution, memory ``O(sqrt(steps))`` checkpoints; needed for ``jax.grad`` and
``jax.jacrev``. ``adjoint="forward"`` uses ``diffrax.ForwardMode``: forward-mode (JVP)
through the solver, for ``jax.jacfwd`` / ``jax.jvp``, cheaper when differentiating with
respect to few parameters (the sensitivity map). ``BacksolveAdjoint`` is not offered:
it integrates the state backwards in time, where the layer's contraction at
``~1e6 s^-1`` becomes an expansion.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import xarray as xr
from jaxtyping import Array, ArrayLike, Float

from ._classify import classify_grid, grid_values
from ._dataset import VARIABLE_ATTRS, global_attrs, parameter_coords
from ._grid import make_grid
from ._model import DEFAULT_PARAMETERS, DEFAULT_Y0, PARAMETER_ATTRS, PARAMETER_NAMES
from ._options import positive_number

__all__ = [
    "AMPLITUDE_STATUS_MEANINGS",
    "DEFAULT_SMOOTHING",
    "amplitudes",
    "sensitivity_map",
]

#: Default half-width ``eps`` [m/s] of the ``tanh`` friction smoothing.
DEFAULT_SMOOTHING: float = 1e-5
#: Default relative/absolute tolerance of the implicit solve (float64).
DEFAULT_GRAD_TOL: float = 1e-10
#: Default sampling step [s] of the analysis window.
DEFAULT_DT_SAMPLE: float = 0.01
#: Default maximum number of solver steps.
DEFAULT_GRAD_MAX_STEPS: int = 400_000
#: Status codes of :func:`sensitivity_map` (CF ``flag_meanings``).
AMPLITUDE_STATUS_MEANINGS: tuple[str, ...] = ("ok", "chaotic", "solver_failed")

_NEWTON_RTOL = 1e-3
_NEWTON_ATOL = 1e-6
_ADJOINTS = ("reverse", "forward")
_MEASURES = ("max", "softmax")


# --------------------------------------------------------------------------------------
# Smooth model
# --------------------------------------------------------------------------------------


def _vector_field(t, q: Float[Array, 4], args) -> Float[Array, 4]:
    """``q' = f(q)`` of eq. (1) with ``sign(w)`` replaced by ``tanh(w / eps)``."""
    del t
    p, eps = args
    v0, T01, T02, m1, m2, k1, k2, vstar1, vstar2 = p
    x1, u1, x2, u2 = q[0], q[1], q[2], q[3]
    f1 = -(k1 + k2) * x1 + k2 * x2
    f2 = k2 * (x1 - x2)

    def friction(T0, vstar, w):
        return T0 * jnp.tanh(w / eps) - 0.75 * T0 / vstar * w + 0.25 * T0 / vstar**3 * w**3

    a1 = (f1 + friction(T01, vstar1, v0 - u1)) / m1
    a2 = (f2 + friction(T02, vstar2, v0 - u2)) / m2
    return jnp.stack([u1, a1, u2, a2])


# --------------------------------------------------------------------------------------
# Extrema of sampled trajectories
# --------------------------------------------------------------------------------------


def _hermite(p0, p1, m0, m1, h, s):
    s2 = s * s
    s3 = s2 * s
    return (
        (2 * s3 - 3 * s2 + 1) * p0
        + (s3 - 2 * s2 + s) * h * m0
        + (-2 * s3 + 3 * s2) * p1
        + (s3 - s2) * h * m1
    )


def _hermite_slope(p0, p1, m0, m1, h, s):
    s2 = s * s
    return (
        (6 * s2 - 6 * s) * p0
        + (3 * s2 - 4 * s + 1) * h * m0
        + (-6 * s2 + 6 * s) * p1
        + (3 * s2 - 2 * s) * h * m1
    )


def _hermite_curvature(p0, p1, m0, m1, h, s):
    return (12 * s - 6) * p0 + (6 * s - 4) * h * m0 + (6 - 12 * s) * p1 + (6 * s - 2) * h * m1


def _refined_max(x: Float[Array, " n"], u: Float[Array, " n"], h) -> Float[Array, ""]:
    """Max of the cubic Hermite interpolant near the largest sample (envelope-exact).

    The bracketing interval is chosen from the sign of the velocity at the largest
    sample; the interior maximiser ``s*`` is found by Newton's method on the
    interpolant's slope with ``stop_gradient`` (so the derivative is the interpolated
    sensitivity at ``s*``, the envelope theorem). An extremum at the window boundary
    (no interior stationary point) returns the boundary sample.
    """
    n = x.shape[0]
    xs = jax.lax.stop_gradient(x)
    us = jax.lax.stop_gradient(u)
    k = jnp.argmax(xs)
    right = us[k] > 0  # the maximum lies after sample k
    lo = jnp.clip(jnp.where(right, k, k - 1), 0, n - 2)
    p0, p1, m0, m1 = xs[lo], xs[lo + 1], us[lo], us[lo + 1]
    # Newton on the slope from the largest sample's end; clipped to the interval.
    s = jnp.where(lo == k, 0.0, 1.0).astype(x.dtype)
    for _ in range(8):
        g = _hermite_slope(p0, p1, m0, m1, h, s)
        c = _hermite_curvature(p0, p1, m0, m1, h, s)
        step = jnp.where(c < 0, -g / jnp.where(c < 0, c, -1.0), 0.0)
        s = jnp.clip(s + step, 0.0, 1.0)
    interior = (m0 >= 0) & (m1 <= 0)  # a stationary point inside the interval
    s = jnp.where(interior, s, jnp.where(lo == k, 0.0, 1.0).astype(x.dtype))
    s = jax.lax.stop_gradient(s)
    return _hermite(x[lo], x[lo + 1], u[lo], u[lo + 1], h, s)


def _soft_max(x: Float[Array, " n"], tau) -> Float[Array, ""]:
    return tau * (jax.nn.logsumexp(x / tau) - jnp.log(jnp.asarray(x.shape[0], x.dtype)))


# --------------------------------------------------------------------------------------
# Option checks (static, before tracing)
# --------------------------------------------------------------------------------------


def _is_concrete(value) -> bool:
    return not isinstance(value, jax.core.Tracer)


def _check_static_parameter(name: str, value) -> None:
    """Check a model parameter given as a concrete number (tracers are checked in-graph)."""
    if not _is_concrete(value):
        return
    arr = np.asarray(value)
    if arr.shape != ():
        raise ValueError(
            f"`{name}` must be a scalar (use jax.vmap for a batch), got shape {arr.shape}."
        )
    if not np.issubdtype(arr.dtype, np.floating) and not np.issubdtype(arr.dtype, np.integer):
        raise ValueError(f"`{name}` must be a real number, got {value!r}.")
    v = float(arr)
    if not math.isfinite(v):
        raise ValueError(f"`{name}` must be finite, got {value!r}.")
    if name in ("v0", "T01", "T02") and v < 0:
        raise ValueError(f"`{name}` must be non-negative, got {value!r}.")
    if name not in ("v0", "T01", "T02") and v <= 0:
        raise ValueError(f"`{name}` must be positive, got {value!r}.")


class _Config(eqx.Module):
    """Static configuration of one amplitude solve (hashable, validated)."""

    t_end: float = eqx.field(static=True)
    t_transient: float = eqx.field(static=True)
    n_samples: int = eqx.field(static=True)
    smoothing: float = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    adjoint: str = eqx.field(static=True)
    measure: str = eqx.field(static=True)
    softness: float = eqx.field(static=True)


def _make_config(
    *,
    t_end,
    t_transient,
    dt_sample,
    smoothing,
    rtol,
    atol,
    max_steps,
    adjoint,
    measure,
    softness,
) -> _Config:
    t_end = positive_number("t_end", t_end)
    try:
        t_transient = float(t_transient)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`t_transient` must be a number, got {t_transient!r}.") from e
    if not (math.isfinite(t_transient) and 0 <= t_transient < t_end):
        raise ValueError(
            f"need 0 <= t_transient < t_end, got t_transient={t_transient!r}, t_end={t_end!r}."
        )
    dt_sample = positive_number("dt_sample", dt_sample)
    n = round((t_end - t_transient) / dt_sample)
    if n < 2:
        raise ValueError(
            f"`dt_sample` = {dt_sample} leaves fewer than 3 samples in the window "
            f"[{t_transient}, {t_end}]."
        )
    smoothing = positive_number("smoothing", smoothing)
    if smoothing >= 1:
        raise ValueError(f"`smoothing` must lie in (0, 1) [m/s], got {smoothing!r}.")
    rtol = positive_number("rtol", rtol)
    atol = positive_number("atol", atol)
    if not (isinstance(max_steps, int | np.integer) and not isinstance(max_steps, bool)):
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if max_steps <= 0:
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if adjoint not in _ADJOINTS:
        raise ValueError(f"`adjoint` must be one of {_ADJOINTS}, got {adjoint!r}.")
    if measure not in _MEASURES:
        raise ValueError(f"`measure` must be one of {_MEASURES}, got {measure!r}.")
    softness = positive_number("softness", softness)
    return _Config(
        t_end=t_end,
        t_transient=t_transient,
        n_samples=int(n) + 1,
        smoothing=smoothing,
        rtol=rtol,
        atol=atol,
        max_steps=int(max_steps),
        adjoint=adjoint,
        measure=measure,
        softness=softness,
    )


# --------------------------------------------------------------------------------------
# The solve
# --------------------------------------------------------------------------------------


def _amplitudes_and_status(
    params: Float[Array, 9], y0: Float[Array, 4], cfg: _Config, *, throw: bool
) -> tuple[Float[Array, 2], Array]:
    """``(A_1, A_2)`` and the diffrax result code (0 = success) for one parameter set."""
    dtype = params.dtype
    ts = jnp.linspace(cfg.t_transient, cfg.t_end, cfg.n_samples, dtype=dtype)
    h = jnp.asarray((cfg.t_end - cfg.t_transient) / (cfg.n_samples - 1), dtype)
    adjoint = (
        diffrax.RecursiveCheckpointAdjoint() if cfg.adjoint == "reverse" else diffrax.ForwardMode()
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_vector_field),
        _solver(cfg),
        t0=jnp.asarray(0.0, dtype),
        t1=jnp.asarray(cfg.t_end, dtype),
        dt0=jnp.asarray(1e-3, dtype),
        y0=y0,
        args=(params, jnp.asarray(cfg.smoothing, dtype)),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=cfg.rtol, atol=cfg.atol),
        max_steps=cfg.max_steps,
        adjoint=adjoint,
        throw=throw,
    )
    ys = sol.ys
    amps = []
    for i in range(2):
        x, u = ys[:, 2 * i], ys[:, 2 * i + 1]
        if cfg.measure == "max":
            hi = _refined_max(x, u, h)
            lo = -_refined_max(-x, -u, h)
        else:
            tau = jnp.asarray(cfg.softness, dtype)
            hi = _soft_max(x, tau)
            lo = -_soft_max(-x, tau)
        amps.append(0.5 * (hi - lo))
    amp = jnp.stack(amps)
    ok = sol.result == diffrax.RESULTS.successful
    amp = jnp.where(ok & jnp.all(jnp.isfinite(ys)), amp, jnp.nan)
    code = jnp.where(ok, 0, 1).astype(jnp.int8)
    return amp, code


def _solver(cfg: _Config) -> diffrax.AbstractSolver:
    """``Kvaerno5`` with a full Newton root finder (see the module docstring)."""
    return diffrax.Kvaerno5(root_finder=optx.Newton(rtol=_NEWTON_RTOL, atol=_NEWTON_ATOL))


def _pack_params(values: Sequence, dtype) -> Float[Array, 9]:
    return jnp.stack([jnp.asarray(v, dtype=dtype) for v in values])


def _float_dtype():
    return jnp.asarray(0.0).dtype


def amplitudes(
    v0: Float[ArrayLike, ""],
    T01: Float[ArrayLike, ""],
    T02: Float[ArrayLike, ""],
    *,
    m1: Float[ArrayLike, ""] = DEFAULT_PARAMETERS["m1"],
    m2: Float[ArrayLike, ""] = DEFAULT_PARAMETERS["m2"],
    k1: Float[ArrayLike, ""] = DEFAULT_PARAMETERS["k1"],
    k2: Float[ArrayLike, ""] = DEFAULT_PARAMETERS["k2"],
    vstar1: Float[ArrayLike, ""] = DEFAULT_PARAMETERS["vstar1"],
    vstar2: Float[ArrayLike, ""] = DEFAULT_PARAMETERS["vstar2"],
    y0: Float[ArrayLike, 4] = DEFAULT_Y0,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    dt_sample: float = DEFAULT_DT_SAMPLE,
    smoothing: float = DEFAULT_SMOOTHING,
    rtol: float = DEFAULT_GRAD_TOL,
    atol: float = DEFAULT_GRAD_TOL,
    max_steps: int = DEFAULT_GRAD_MAX_STEPS,
    adjoint: str = "reverse",
    measure: str = "max",
    softness: float = 1e-3,
    throw: bool = True,
) -> Float[Array, 2]:
    r"""Differentiable characteristic amplitudes ``(A_1, A_2)`` of one parameter set [m].

    :math:`A_i = (\max x_i - \min x_i) / 2` over the analysis window
    ``[t_transient, t_end]`` of the trajectory of equation (1) of Awrejcewicz, Dzyubak &
    Grebogi (2005) from ``y0`` (the paper's amplitude of section 3, also returned as
    ``amplitude`` by :func:`~stickslip_jax.classify_grid`), computed on the
    ``tanh``-regularised friction law so that it can be differentiated: works under
    ``jax.jit``, ``jax.vmap``, ``jax.grad``, ``jax.jacrev`` (``adjoint="reverse"``) and
    ``jax.jacfwd`` / ``jax.jvp`` (``adjoint="forward"``), with respect to every model
    parameter and ``y0``. See the module docstring (``stickslip_jax._gradients``) for
    the method, its convergence and the validation.

    **Arguments** (scalars; SI units; batch with ``jax.vmap``):

    - ``v0`` [m/s], ``T01``, ``T02`` [N] (non-negative); ``m1``, ``m2`` [kg], ``k1``,
      ``k2`` [N/m], ``vstar1``, ``vstar2`` [m/s] (positive; default the paper's 4, 3,
      11.77, 7.85, 4, 3).
    - ``y0``: initial state ``(x1, x1', x2, x2')`` (default ``(0.01, 0.5, 0.01, 0.5)``).

    **Protocol** (static): ``t_end = 120`` s, ``t_transient = 60`` s.

    **Numerics** (static):

    - ``dt_sample = 0.01`` s: sampling step of the window; extrema are refined on the
      cubic Hermite interpolant (error ``O(dt_sample^4)``).
    - ``smoothing = 1e-5`` m/s: the width ``eps`` of ``sign(w) ~ tanh(w / eps)``; value
      error ``O(eps)``.
    - ``rtol = atol = 1e-10``: tolerances of ``diffrax.Kvaerno5`` (Newton root finder)
      with a ``PIDController``; ``max_steps = 400_000``. Looser tolerances give the
      value but not the derivative (several percent off at ``1e-8``).
    - ``adjoint``: ``"reverse"`` (``diffrax.RecursiveCheckpointAdjoint``; for
      ``grad``/``jacrev``) or ``"forward"`` (``diffrax.ForwardMode``; for
      ``jacfwd``/``jvp``, cheaper for one to three parameters).
    - ``measure``: ``"max"`` (the amplitude; at equal extrema the derivative is a
      subgradient, that of the first sampled extremum) or ``"softmax"`` (smooth
      surrogate ``tau log mean exp(x / tau)`` with ``tau = softness`` [m], biased low by
      up to ``tau log N``; for optimisation objectives only).
    - ``throw``: if ``True`` (default) a failed solve (``max_steps`` reached) raises;
      if ``False`` it returns NaN amplitudes (use :func:`sensitivity_map` for a grid:
      it reports failures in ``status``).

    **Returns** an array of shape ``(2,)``, ``(A_1, A_2)`` [m], float64. Float64 must
    be enabled (``jax.config.update("jax_enable_x64", True)`` or inside
    ``with jax.enable_x64(True):``); otherwise a ``ValueError`` is raised.

    **Chaotic points:** the finite-time amplitude of a chaotic trajectory is computed
    correctly, but its derivative is not meaningful (it grows exponentially with
    ``t_end`` and changes sign on fine parameter scales); check regularity first (e.g.
    with ``classify_grid``), as :func:`sensitivity_map` does.

    Example:

    >>> import jax, stickslip_jax as ss
    >>> jax.config.update("jax_enable_x64", True)
    >>> dA_dv0 = jax.jacrev(lambda v: ss.amplitudes(v, 30.0, 19.62))(2.5)  # ~(0.241, -0.064)
    """
    names = PARAMETER_NAMES
    values = (v0, T01, T02, m1, m2, k1, k2, vstar1, vstar2)
    for name, value in zip(names, values, strict=True):
        _check_static_parameter(name, value)
    cfg = _make_config(
        t_end=t_end,
        t_transient=t_transient,
        dt_sample=dt_sample,
        smoothing=smoothing,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        adjoint=adjoint,
        measure=measure,
        softness=softness,
    )
    if not isinstance(throw, bool):
        raise ValueError(f"`throw` must be True or False, got {throw!r}.")
    dtype = _float_dtype()
    if dtype != jnp.float64:
        raise ValueError(
            "amplitudes() needs float64 (its tolerances, 1e-10 by default, are below float32 "
            "resolution): call jax.config.update('jax_enable_x64', True) first, or call it "
            "inside `with jax.enable_x64(True):`."
        )
    if _is_concrete(y0) and np.shape(y0) != (4,):
        raise ValueError(f"`y0` must have shape (4,), got shape {np.shape(y0)}.")
    y0_arr = jnp.asarray(y0, dtype=dtype)
    if y0_arr.shape != (4,):
        raise ValueError(f"`y0` must have shape (4,), got shape {y0_arr.shape}.")
    params = _pack_params(values, dtype)
    # Traced parameters are checked in the graph.
    params = eqx.error_if(
        params,
        jnp.any(params[:3] < 0) | jnp.any(params[3:] <= 0) | ~jnp.all(jnp.isfinite(params)),
        "amplitudes: v0, T01, T02 must be non-negative and m1, m2, k1, k2, vstar1, vstar2 "
        "positive and finite.",
    )
    amp, _ = _amplitudes_and_status(params, y0_arr, cfg, throw=throw)
    return amp


# --------------------------------------------------------------------------------------
# Sensitivity map
# --------------------------------------------------------------------------------------

_SENSITIVITY_VALID = (
    "m1, m2, k1, k2, vstar1, vstar2, wrt, y0, t_end, t_transient, dt_sample, smoothing, "
    "rtol, atol, max_steps, classification, classify_options"
).split(", ")


def _derivative_name(name: str) -> str:
    return f"d_amplitude_d_{name}"


def _derivative_units(name: str) -> str:
    units = PARAMETER_ATTRS[name][1]
    return {
        "m s-1": "s",
        "N": "m N-1",
        "kg": "m kg-1",
        "N m-1": "m2 N-1",
    }.get(units, f"m ({units})-1")


def sensitivity_map(
    v0=None,
    T01=None,
    T02=None,
    *,
    m1=DEFAULT_PARAMETERS["m1"],
    m2=DEFAULT_PARAMETERS["m2"],
    k1=DEFAULT_PARAMETERS["k1"],
    k2=DEFAULT_PARAMETERS["k2"],
    vstar1=DEFAULT_PARAMETERS["vstar1"],
    vstar2=DEFAULT_PARAMETERS["vstar2"],
    wrt: str | Sequence[str] = ("v0",),
    y0=DEFAULT_Y0,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    dt_sample: float = DEFAULT_DT_SAMPLE,
    smoothing: float = DEFAULT_SMOOTHING,
    rtol: float = DEFAULT_GRAD_TOL,
    atol: float = DEFAULT_GRAD_TOL,
    max_steps: int = DEFAULT_GRAD_MAX_STEPS,
    classification: xr.Dataset | None = None,
    classify_options: dict | None = None,
    **unknown,
) -> xr.Dataset:
    r"""Sensitivities ``dA_i/dp`` of the amplitudes over a parameter grid, as a Dataset.

    For every grid point, ``(A_1, A_2)`` of :func:`amplitudes` and its derivatives with
    respect to the parameters ``wrt`` (forward mode, ``jax.vmap(jax.jacfwd(...))`` with
    ``diffrax.ForwardMode``), in float64. Chaotic points (by the paper's twin test of
    :func:`~stickslip_jax.classify_grid`, computed on the same grid unless
    ``classification`` is given) have no meaningful derivative: their derivatives are
    NaN *and* flagged ``status = 1`` (``chaotic``); failed solves are NaN and
    ``status = 2`` (``solver_failed``). The amplitudes are kept at chaotic points.

    **Arguments:** ``v0``, ``T01``, ``T02`` and the other model parameters as in
    :func:`~stickslip_jax.classify_grid` (scalars or 1-D arrays; every 1-D array becomes
    a dimension named after it; ``None`` takes the paper's default, for ``v0 = T01 =
    T02 = None`` the paper's section ``T02 = 19.62``). ``wrt``: a name or names from
    ``PARAMETER_NAMES`` (default ``("v0",)``). Protocol and numerics as in
    :func:`amplitudes`. ``classification``: a Dataset of ``classify_grid`` on the same
    grid (its ``chaotic`` and ``status`` are used); ``classify_options``: further
    keyword arguments for the ``classify_grid`` call otherwise.

    **Returns** an ``xarray.Dataset`` with dims named after the swept parameters and
    ``oscillator = [1, 2]``: ``amplitude`` [m] (smoothed model), one
    ``d_amplitude_d_<p>`` per ``wrt`` entry (units ``m`` per unit of ``p``), the
    classification's ``chaotic`` (0/1), ``status`` (0 ok, 1 chaotic, 2 solver_failed;
    ``chaotic`` if either oscillator is) and ``classification_status``; every variable
    has ``long_name`` and ``units``. Plot e.g. with
    ``ds.d_amplitude_d_v0.sel(oscillator=1).plot(x="v0", y="T01")`` (see
    ``notebooks/03_gradients.ipynb``); ``status == 1`` marks the chaotic points.
    """
    if unknown:
        names = ", ".join(f"`{k}`" for k in sorted(unknown))
        raise ValueError(
            f"sensitivity_map() got unknown keyword argument(s) {names}. "
            f"Valid keyword arguments: {', '.join(_SENSITIVITY_VALID)}."
        )
    wrt_t = (wrt,) if isinstance(wrt, str) else tuple(wrt)
    if not wrt_t or any(w not in PARAMETER_NAMES for w in wrt_t) or len(set(wrt_t)) != len(wrt_t):
        raise ValueError(f"`wrt` must be distinct names from {PARAMETER_NAMES}, got {wrt!r}.")
    values = grid_values(v0, T01, T02, m1=m1, m2=m2, k1=k1, k2=k2, vstar1=vstar1, vstar2=vstar2)
    grid = make_grid(values)
    cfg = _make_config(
        t_end=t_end,
        t_transient=t_transient,
        dt_sample=dt_sample,
        smoothing=smoothing,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        adjoint="forward",
        measure="max",
        softness=1e-3,
    )
    y0_np = np.asarray(y0, dtype=np.float64)
    if y0_np.shape != (4,) or not np.all(np.isfinite(y0_np)):
        raise ValueError(f"`y0` must be 4 finite numbers, got {y0!r}.")
    if classification is None:
        opts = dict(classify_options or {})
        classification = classify_grid(
            **{k: v for k, v in values.items()},
            y0=tuple(float(v) for v in y0_np),
            t_end=cfg.t_end,
            t_transient=cfg.t_transient,
            **opts,
        )
    elif classify_options:
        raise ValueError("give either `classification` or `classify_options`, not both.")
    _check_classification(classification, grid)

    index = [PARAMETER_NAMES.index(w) for w in wrt_t]
    points = np.stack([grid.points[n] for n in PARAMETER_NAMES], axis=-1)  # (N, 9)
    with jax.enable_x64(True):
        amp, jac, code = _map_kernel(
            jnp.asarray(points, jnp.float64), jnp.asarray(y0_np, jnp.float64), cfg, tuple(index)
        )
        amp, jac, code = np.asarray(amp), np.asarray(jac), np.asarray(code)

    dims = tuple(grid.axes)
    shape = grid.shape
    chaotic = np.asarray(classification["chaotic"].transpose(*dims, "oscillator").values)
    cstatus = np.asarray(classification["status"].transpose(*dims).values)
    chaotic_pt = np.any(chaotic.reshape(-1, 2) > 0, axis=-1) | (cstatus.reshape(-1) != 0)
    status = np.where(code != 0, 2, np.where(chaotic_pt, 1, 0)).astype(np.int8)
    jac = np.where((status == 0)[:, None, None], jac, np.nan)

    data_vars = {
        "amplitude": xr.Variable(
            (*dims, "oscillator"),
            amp.reshape(*shape, 2),
            {
                "long_name": "characteristic vibration amplitude A_i = (max x_i - min x_i) / 2 "
                "(tanh-smoothed friction)",
                "units": "m",
            },
        )
    }
    for j, name in enumerate(wrt_t):
        data_vars[_derivative_name(name)] = xr.Variable(
            (*dims, "oscillator"),
            jac[:, :, j].reshape(*shape, 2),
            {
                "long_name": f"sensitivity dA_i/d{name} of the amplitude to the "
                f"{PARAMETER_ATTRS[name][0]} (NaN where status != ok)",
                "units": _derivative_units(name),
            },
        )
    data_vars["chaotic"] = xr.Variable(
        (*dims, "oscillator"), chaotic.astype(np.int8), dict(VARIABLE_ATTRS["chaotic"])
    )
    data_vars["status"] = xr.Variable(
        dims,
        status.reshape(shape),
        {
            "long_name": "status of the sensitivity (chaotic: derivative not meaningful)",
            "units": "1",
            "flag_values": np.arange(len(AMPLITUDE_STATUS_MEANINGS), dtype=np.int8),
            "flag_meanings": " ".join(AMPLITUDE_STATUS_MEANINGS),
        },
    )
    data_vars["classification_status"] = xr.Variable(
        dims,
        cstatus.astype(np.int8),
        {**VARIABLE_ATTRS["status"], "long_name": "solver status of the classification"},
    )
    config = {
        **{f"param_{k}": v for k, v in grid.scalars.items()},
        "swept": ",".join(grid.axes) if grid.axes else "none",
        "wrt": ",".join(wrt_t),
        "y0": [float(v) for v in y0_np],
        "t_end": cfg.t_end,
        "t_transient": cfg.t_transient,
        "dt_sample": (cfg.t_end - cfg.t_transient) / (cfg.n_samples - 1),
        "smoothing": cfg.smoothing,
        "rtol": cfg.rtol,
        "atol": cfg.atol,
        "max_steps": cfg.max_steps,
        "solver": "Kvaerno5 (optimistix.Newton root finder)",
        "adjoint": "ForwardMode (jax.jacfwd)",
        "friction_law": "T0i tanh(w / smoothing) - a_i w + b_i w^3",
    }
    return xr.Dataset(
        data_vars,
        coords=parameter_coords(grid),
        attrs=global_attrs("stickslip_jax sensitivity_map", config),
    )


def _check_classification(ds, grid) -> None:
    if not isinstance(ds, xr.Dataset) or "chaotic" not in ds or "status" not in ds:
        raise ValueError(
            "`classification` must be a Dataset of classify_grid with `chaotic` and `status`."
        )
    for name, axis in grid.axes.items():
        if name not in ds.dims or not np.allclose(ds[name].values, axis, rtol=0, atol=1e-12):
            raise ValueError(f"`classification` does not have the grid's `{name}` axis.")
    extra = [d for d in ds["status"].dims if d not in grid.axes]
    if extra:
        raise ValueError(f"`classification` has dimensions {extra} that the grid lacks.")


@eqx.filter_jit
def _map_kernel(points, y0, cfg: _Config, index: tuple[int, ...]):
    """vmap over points of (A, dA/dp[index], status code), forward mode."""

    def one(p):
        def amp_of(sub):
            full = p.at[jnp.asarray(index)].set(sub)
            amp, code = _amplitudes_and_status(full, y0, cfg, throw=False)
            return amp, (amp, code)

        jac, (amp, code) = jax.jacfwd(amp_of, has_aux=True)(p[jnp.asarray(index)])
        return amp, jac, code

    return jax.vmap(one)(points)
