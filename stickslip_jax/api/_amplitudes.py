r"""Differentiable characteristic amplitudes ``A_i`` and sensitivity maps.

The classification (:func:`~stickslip_jax.classify_grid`) integrates a smoothed system
*plus a sticking projection* (``numerics.ProjectedSolver``): the projection switches a
mass discretely between slip and stick, so differentiating through it is wrong (the
derivative of the switch is zero almost everywhere and ill-defined at the switch; a
naive ``jax.grad`` gives values like ``1e10`` or NaN where finite differences give
``0.24``). This module differentiates a different, *smooth* model instead, built from the same
system object (``numerics.smooth_field``).

**Method: Filippov regularisation without projection.** ``sign(w)`` in each friction
law is replaced by a smooth function of width ``smoothing = eps`` [m/s], e.g. for the
paper's law (eq. (1) of Awrejcewicz, Dzyubak & Grebogi 2005)::

    T_i(w) = T0i tanh(w / eps) - a_i w + b_i w^3,   a_i = 3 T0i / (4 v*_i),
                                                     b_i = T0i / (4 v*_i^3)

(a static limit above the kinetic one, as in Coulomb friction with ``F_s > F_k``, is
kept as a plateau of the law inside the layer; see ``numerics._smooth``): a C-infinity
vector field whose solutions converge to the non-smooth (Filippov)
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

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxtyping import Array, Float

from ..models import AbstractBeltSystem, parameter_values, with_parameters
from ..models._parameters import is_concrete
from ..numerics import (
    max_step,
    refined_max,
    smooth_field,
    smooth_initial_state,
    soft_max,
    status_of,
)
from ._amplitude_options import (
    DEFAULT_DT_SAMPLE,
    DEFAULT_GRAD_MAX_STEPS,
    DEFAULT_SMOOTHING,
    NEWTON_ATOL,
    NEWTON_RTOL,
    AmplitudeConfig,
    make_config,
)
from ._arguments import bind_parameters, check_point_values, system_argument, traced_checks

__all__ = ["amplitudes", "amplitudes_and_status"]


# --------------------------------------------------------------------------------------
# The solve
# --------------------------------------------------------------------------------------


def amplitudes_and_status(
    system: AbstractBeltSystem, y0: Float[Array, " 2n"], cfg: AmplitudeConfig, *, throw: bool
) -> tuple[Float[Array, " n"], Array]:
    """``(A_1, ..., A_n)`` (NaN where the solve failed) and the solve's status flag
    (``STATUS_MEANINGS``) of one system."""
    dtype = y0.dtype
    ts = jnp.linspace(cfg.t_transient, cfg.t_end, cfg.n_samples, dtype=dtype)
    h = jnp.asarray((cfg.t_end - cfg.t_transient) / (cfg.n_samples - 1), dtype)
    adjoint = (
        diffrax.RecursiveCheckpointAdjoint() if cfg.adjoint == "reverse" else diffrax.ForwardMode()
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(smooth_field),
        diffrax.Kvaerno5(root_finder=optx.Newton(rtol=NEWTON_RTOL, atol=NEWTON_ATOL)),
        t0=jnp.asarray(0.0, dtype),
        t1=jnp.asarray(cfg.t_end, dtype),
        dt0=jnp.asarray(1e-3, dtype),
        y0=smooth_initial_state(system, y0),
        args=(system, jnp.asarray(cfg.smoothing, dtype)),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(
            rtol=cfg.rtol, atol=cfg.atol, dtmax=max_step(system, dtype)
        ),
        max_steps=cfg.max_steps,
        adjoint=adjoint,
        throw=throw,
    )
    ys = sol.ys[:, : y0.shape[0]]
    amps = []
    for i in range(y0.shape[0] // 2):
        x, u = ys[:, 2 * i], ys[:, 2 * i + 1]
        if cfg.measure == "max":
            hi = refined_max(x, u, h)
            lo = -refined_max(-x, -u, h)
        else:
            tau = jnp.asarray(cfg.softness, dtype)
            hi = soft_max(x, tau)
            lo = -soft_max(-x, tau)
        amps.append(0.5 * (hi - lo))
    amp = jnp.stack(amps)
    status = status_of(sol.result, ys)
    return jnp.where(status == 0, amp, jnp.nan), status


@eqx.filter_jit
def _checked_amplitudes(system, y0, cfg, throw):
    """:func:`amplitudes`' traced part, compiled as one program (called eagerly, as
    under a plain ``jax.grad``, each of its operations would compile on its own)."""
    full = traced_checks(system, parameter_values(system), y0.dtype)
    return amplitudes_and_status(with_parameters(system, full), y0, cfg, throw=throw)[0]


def amplitudes(
    *values,
    system: AbstractBeltSystem | None = None,
    y0=None,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    dt_sample: float = DEFAULT_DT_SAMPLE,
    smoothing: float = DEFAULT_SMOOTHING,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = DEFAULT_GRAD_MAX_STEPS,
    adjoint: str = "reverse",
    measure: str = "max",
    softness: float = 1e-3,
    throw: bool = True,
    **parameters,
) -> Float[Array, " n"]:
    r"""Differentiable characteristic amplitudes ``(A_1, ..., A_n)`` of one system [m].

    :math:`A_i = (\max x_i - \min x_i) / 2` over the analysis window
    ``[t_transient, t_end]`` of the trajectory from ``y0`` (the paper's amplitude of
    section 3, also returned as ``amplitude`` by :func:`~stickslip_jax.classify_grid`),
    computed on a ``tanh``-regularised friction law so that it can be differentiated:
    works under ``jax.jit``, ``jax.vmap``, ``jax.grad``, ``jax.jacrev``
    (``adjoint="reverse"``) and ``jax.jacfwd`` / ``jax.jvp`` (``adjoint="forward"``),
    with respect to every parameter and ``y0``. See the module docstring
    (``stickslip_jax.api._amplitudes``) for the method, its convergence and the
    validation.

    **Arguments:**

    - ``*values``: parameter values bound to the system's parameters in order (for the
      paper's system ``v0, T01, T02``, as ``amplitudes(2.5, 30.0, 19.62)``); the others
      by name (``m1=4.0``, ...; any of ``system.parameters()``), scalars (batch with
      ``jax.vmap``). Missing ones keep the system's values.
    - ``system``: the system (default the paper's
      :class:`~stickslip_jax.models.TwoMassBelt`).
    - ``y0``: the initial state (default the system's ``initial_state()``).
    - ``t_end = 120`` s, ``t_transient = 60`` s. The number of samples of the window
      (``(t_end - t_transient) / dt_sample``, rounded) fixes the compiled program;
      another window of as many samples, smoothing or tolerance compiles nothing new.
    - ``dt_sample = 0.01`` s: sampling step of the window; extrema are refined on the
      cubic Hermite interpolant (error ``O(dt_sample^4)``).
    - ``smoothing = 1e-5`` m/s: the width ``eps`` of ``sign(w) ~ tanh(w / eps)``; value
      error ``O(eps)``.
    - ``rtol = atol = 1e-10`` (``None``: ``min(1e-10, 1e-5 s/m * smoothing)``, so a
      narrower smoothing gets a tighter tolerance): tolerances of ``diffrax.Kvaerno5``
      (Newton root finder) with a ``PIDController``; ``max_steps = 400_000``. Looser
      tolerances give the value but not the derivative (several percent off at
      ``1e-8``; ``smoothing = 1e-6`` at ``1e-10``: 77 % off on a 3-block chain).
    - ``adjoint``: ``"reverse"`` (``diffrax.RecursiveCheckpointAdjoint``; for
      ``grad``/``jacrev``) or ``"forward"`` (``diffrax.ForwardMode``; for
      ``jacfwd``/``jvp``, cheaper for one to three parameters).
    - ``measure``: ``"max"`` (the amplitude; at equal extrema the derivative is a
      subgradient, that of the first sampled extremum) or ``"softmax"`` (smooth
      surrogate ``tau log mean exp(x / tau)`` with ``tau = softness`` [m], biased low by
      up to ``tau log N``; for optimisation objectives only).
    - ``throw``: if ``True`` (default) a failed solve (``max_steps`` reached) raises;
      if ``False`` it returns NaN amplitudes.

    **Returns** an array of shape ``(n,)`` [m], float64. Float64 must be enabled
    (``jax.config.update("jax_enable_x64", True)`` or inside
    ``with jax.enable_x64(True):``); otherwise a ``ValueError`` is raised.

    **Chaotic points:** the finite-time amplitude of a chaotic trajectory is computed
    correctly, but its derivative is not meaningful (it grows exponentially with
    ``t_end``); check regularity first (e.g. with ``classify_grid``), as
    :func:`~stickslip_jax.sensitivity_map` does.

    Example:

    >>> import jax, stickslip_jax as ss
    >>> jax.config.update("jax_enable_x64", True)
    >>> dA_dv0 = jax.jacrev(lambda v: ss.amplitudes(v, 30.0, 19.62))(2.5)  # ~(0.241, -0.064)
    """
    system = system_argument(system, "amplitudes", positional=False)
    bound = bind_parameters("amplitudes", system, values, parameters)
    check_point_values(system, bound)
    cfg = make_config(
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
    dtype = jnp.asarray(0.0).dtype
    if dtype != jnp.float64:
        raise ValueError(
            "amplitudes() needs float64 (its tolerances, 1e-10 by default, are below float32 "
            "resolution): call jax.config.update('jax_enable_x64', True) first, or call it "
            "inside `with jax.enable_x64(True):`."
        )
    y0 = system.initial_state() if y0 is None else y0
    if is_concrete(y0) and np.shape(y0) != (2 * system.n,):
        raise ValueError(f"`y0` must have shape ({2 * system.n},), got shape {np.shape(y0)}.")
    y0_arr = jnp.asarray(y0, dtype=dtype)
    # Every parameter as an array, so that other values compile nothing.
    values = {**parameter_values(system), **bound}
    arrays = {name: jnp.asarray(value, dtype) for name, value in values.items()}
    system = with_parameters(system, arrays)
    return _checked_amplitudes(system, y0_arr, cfg.traced(dtype), throw)
