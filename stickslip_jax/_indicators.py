"""Solve -> reductions: the paper's indicators for one parameter point.

Two solves per point (paper, sections 3-5), in two passes (:func:`nominal_pass`, then
:func:`twin_pass`; :func:`classify_point` is the two together):

1. the nominal trajectory, accumulating the extrema of ``x_i`` over the analysis
   window (characteristic amplitudes ``A_i``, eq. after (2)) and the stick intervals
   (eq. (4));
2. nominal and twin together, the twin's initial positions shifted by
   ``perturbation * A_i``, accumulating ``max |x_i - x~_i|`` over the window.

Then ``D_i = max|x_i - x~_i| / A_i``, chaotic when ``D_i > alpha`` (eq. (6)), the
stick classes and condition (5) ``v0 max dt_st,i > delta A_i``.

Further indicators (``Numerics.indicators``, see ``_chaos.py``) add outputs and solves:
``"orbit"`` samples the twin solve over the window (SaveAt, same steps), ``"lyapunov"``
adds a Benettin solve of two copies and ``"zero_one"`` a long sampled nominal solve.
Without ``"twin"`` the twin solve runs only for ``"orbit"`` and its outputs are dropped.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._chaos import AbstractIndicator, TwinTest, find_indicator
from ._model import Params, Regularisation
from ._solve import (
    Args,
    DivergenceMonitor,
    SolveOutput,
    WindowMonitor,
    close_stick_statistics,
    solve_copies,
)

__all__ = [
    "STATE_COMPONENTS",
    "STATUS_MEANINGS",
    "STICK_CLASS_MEANINGS",
    "Numerics",
    "Protocol",
    "classify_point",
    "nominal_pass",
    "status_of",
    "twin_pass",
]

#: Status flags of a point (CF ``flag_meanings``, values 0..4).
STATUS_MEANINGS: tuple[str, ...] = (
    "ok",
    "max_steps_reached",
    "nonfinite",
    "escaped",
    "solver_error",
)

#: Stick classes (paper, Figures 5-6), values 0..4.
STICK_CLASS_MEANINGS: tuple[str, ...] = (
    "slip_slip",
    "stick_lt_0.5",
    "stick_0.5_to_2",
    "stick_2_to_5",
    "stick_gt_5",
)

#: Stick-class bin edges on ``max dt_st`` [s].
STICK_CLASS_EDGES: tuple[float, ...] = (0.5, 2.0, 5.0)

#: Names of the state components, for ``twin_components``.
STATE_COMPONENTS: tuple[str, ...] = ("x1", "v1", "x2", "v2")


class Protocol(eqx.Module):
    """The numerical experiment of the paper; all fields traced (no recompilation).

    - ``y0``: initial state ``(x1, x1', x2, x2')`` [m, m/s]; paper ``(0.01, 0.5, 0.01,
      0.5)``.
    - ``t_end``: end of the simulation [s]; paper 120.
    - ``t_transient``: end of the transient, start of the analysis window [s]; paper 60.
    - ``alpha``: divergence threshold of eq. (6); paper 1/3.
    - ``delta``: threshold of condition (5); paper 0.1.
    - ``perturbation``: twin offset relative to ``A_i``; paper 0.005.
    """

    y0: Float[Array, 4]
    t_end: Float[Array, ""]
    t_transient: Float[Array, ""]
    alpha: Float[Array, ""]
    delta: Float[Array, ""]
    perturbation: Float[Array, ""]


class Numerics(eqx.Module):
    """How the ODEs are solved; part of the compiled function's static configuration.

    - ``solver``: an explicit adaptive diffrax Runge-Kutta solver (default
      ``diffrax.Tsit5()``).
    - ``rtol``, ``atol``: tolerances of the PID step-size controller (traced).
    - ``max_steps``: step budget of one solve.
    - ``regularisation``: see :class:`~stickslip_jax.Regularisation`.
    - ``escape_radius``: a solve stops with status ``escaped`` once ``|q| > radius``.
    - ``twin_components``: indices into ``(x1, x1', x2, x2')`` shifted for the twin.
    - ``indicators``: the resolved chaos indicators (see
      :func:`~stickslip_jax._chaos.resolve_indicators`); default the paper's twin test
      alone. Their float options are traced, their integer and string options static.
    """

    solver: diffrax.AbstractAdaptiveSolver
    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    max_steps: int = eqx.field(static=True)
    regularisation: Regularisation
    escape_radius: float = eqx.field(static=True)
    twin_components: tuple[int, ...] = eqx.field(static=True)
    indicators: tuple[AbstractIndicator, ...] = (TwinTest(),)


def status_of(out: SolveOutput) -> Array:
    """Status flag (see ``STATUS_MEANINGS``) of one solve."""
    ok = out.result == diffrax.RESULTS.successful._value
    max_steps = out.result == diffrax.RESULTS.max_steps_reached._value
    event = out.result == diffrax.RESULTS.event_occurred._value
    finite = jnp.all(jnp.isfinite(out.y["q"]))
    status = jnp.where(
        ok,
        jnp.where(finite, 0, 2),
        jnp.where(max_steps, 1, jnp.where(event, jnp.where(finite, 3, 2), 4)),
    )
    return status.astype(jnp.int8)


def make_args(params: Params, protocol: Protocol, numerics: Numerics) -> Args:
    dtype = protocol.y0.dtype
    return Args(
        params=params,
        band=jnp.asarray(numerics.regularisation.band, dtype),
        t_window=protocol.t_transient,
        t_end=protocol.t_end,
    )


def _solve(q0, args, numerics: Numerics, monitor, ts=None):
    return solve_copies(
        q0,
        args,
        solver=numerics.solver,
        monitor=monitor,
        rtol=numerics.rtol,
        atol=numerics.atol,
        max_steps=numerics.max_steps,
        escape_radius=numerics.escape_radius,
        ts=ts,
    )


def _safe_ratio(num, den):
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1), jnp.where(num > 0, jnp.inf, 0))


def nominal_pass(params: Params, protocol: Protocol, numerics: Numerics) -> dict[str, Array]:
    """Pass 1 of :func:`classify_point`: the nominal solve and its reductions.

    Returns a dict of arrays: per oscillator (shape ``(2,)``) ``amplitude`` [m] (not yet
    masked by the status), ``stick_longest`` [s], ``stick_count`` and ``stick_total``
    [s] (inside the analysis window); per point ``status`` and ``n_steps`` (accepted
    steps) of the nominal solve. The twin solve's initial shift needs ``amplitude``, so
    a sweep runs this pass over its points first; ``n_steps`` then orders the points of
    :func:`twin_pass` (see ``stickslip_jax._batch``).
    """
    args = make_args(params, protocol, numerics)
    nominal = _solve(protocol.y0[None], args, numerics, WindowMonitor())
    acc = nominal.acc
    sticks = close_stick_statistics(acc, nominal.y, args)
    return {
        "amplitude": 0.5 * (acc["xmax"] - acc["xmin"]),
        "stick_longest": sticks["longest"],
        "stick_count": sticks["count"],
        "stick_total": sticks["total"],
        "status": status_of(nominal),
        "n_steps": nominal.num_accepted_steps,
    }


def twin_pass(
    params: Params, nominal: dict[str, Array], protocol: Protocol, numerics: Numerics
) -> dict[str, Array]:
    """Pass 2 of :func:`classify_point`, from the outputs of :func:`nominal_pass`.

    The twin solve (when ``"twin"`` or ``"orbit"`` is among the indicators), the
    separate solves of ``"lyapunov"`` and ``"zero_one"``, the stick classes and
    condition (5), and the status masking; returns the dict of :func:`classify_point`.
    """
    indicators = numerics.indicators
    twin_test = find_indicator(indicators, "twin")
    lyap = find_indicator(indicators, "lyapunov")
    orbit = find_indicator(indicators, "orbit")
    zero_one = find_indicator(indicators, "zero_one")
    args = make_args(params, protocol, numerics)
    q0 = protocol.y0
    amplitude = nominal["amplitude"]
    sticks = {k: nominal[f"stick_{k}"] for k in ("longest", "count", "total")}
    window = protocol.t_end - protocol.t_transient
    statuses = [nominal["status"]]
    n_steps = nominal["n_steps"]
    floats: dict[str, Array] = {}
    flags: dict[str, Array] = {}

    if twin_test is not None or orbit is not None:
        # Twin: shift the chosen components by perturbation * A_i of their oscillator.
        shift = jnp.zeros((4,), q0.dtype)
        for j in numerics.twin_components:
            shift = shift.at[j].set(protocol.perturbation * amplitude[j // 2])
        shift = jnp.where(jnp.isfinite(shift), shift, 0)
        pair = jnp.stack([q0, q0 + shift])
        ts = None if orbit is None else orbit.times(protocol.t_transient, protocol.t_end)
        twin = _solve(pair, args, numerics, DivergenceMonitor(), ts=ts)
        statuses.append(status_of(twin))
        n_steps = n_steps + twin.num_accepted_steps
        if twin_test is not None:
            divergence = _safe_ratio(twin.acc, amplitude)
            chaotic = divergence > protocol.alpha
            floats["divergence"] = divergence
            flags["chaotic"] = chaotic
            flags["hyperchaotic"] = chaotic[0] & chaotic[1]
        if orbit is not None:
            out = orbit.compute(twin.ys["q"], amplitude, protocol.alpha, window)
            floats["orbit_divergence"] = out["orbit_divergence"]
            floats["orbit_phase_shift"] = out["orbit_phase_shift"]
            flags["orbit_chaotic"] = out["orbit_chaotic"]
    # The Lyapunov and 0-1 solves are separate and longer: a failure there (e.g. the
    # step budget of a 1000 s solve) is reported in their own status and NaNs only
    # their own output, so the twin test's results of the point are kept.
    own_status: dict[str, Array] = {}
    for ind in (lyap, zero_one):
        if ind is None:
            continue
        out, solve = ind.compute(q0, args, numerics)
        st = status_of(solve)
        own_status[f"{ind.name}_status"] = st
        nan_own = jnp.asarray(jnp.nan, q0.dtype)
        floats.update({k: jnp.where(st != 0, nan_own, v) for k, v in out.items()})

    longest = sticks["longest"]
    stick_class = jnp.where(
        sticks["count"] > 0,
        1 + sum((longest >= e).astype(jnp.int8) for e in STICK_CLASS_EDGES),
        0,
    ).astype(jnp.int8)
    brief = (sticks["count"] > 0) & (params.v0 * longest > protocol.delta * amplitude)

    status = statuses[-1]
    for s in reversed(statuses[:-1]):
        status = jnp.where(s != 0, s, status)
    failed = status != 0
    nan = jnp.asarray(jnp.nan, q0.dtype)

    def fl(a):
        return jnp.where(failed, nan, a)

    def flag(a):
        return jnp.where(failed, False, a).astype(jnp.int8)

    result = {
        "amplitude": fl(amplitude),
        "max_stick_time": fl(longest),
        "stick_count": jnp.where(failed, 0, sticks["count"]).astype(jnp.int32),
        "stick_fraction": fl(sticks["total"] / window),
        "stick_class": jnp.where(failed, 0, stick_class).astype(jnp.int8),
        "brief_stick": flag(brief),
        "status": status,
        "n_steps": n_steps.astype(jnp.int32),
    }
    result.update({k: fl(v) for k, v in floats.items()})
    result.update({k: flag(v) for k, v in flags.items()})
    result.update(own_status)
    return result


def classify_point(params: Params, protocol: Protocol, numerics: Numerics) -> dict[str, Array]:
    """All indicators of one parameter point (vmap this over a batch).

    Returns a dict of arrays: per oscillator (shape ``(2,)``) ``amplitude``,
    ``max_stick_time``, ``stick_count``, ``stick_fraction``, ``stick_class``,
    ``brief_stick``; per point ``status`` (the first failure of the nominal and twin
    solves) and ``n_steps`` (accepted steps of the nominal and twin solves). Per
    indicator of ``numerics.indicators``: ``"twin"`` ``divergence``, ``chaotic`` (per
    oscillator), ``hyperchaotic``; ``"lyapunov"`` ``lyapunov`` and ``lyapunov_status``;
    ``"orbit"`` ``orbit_divergence``, ``orbit_chaotic`` (per oscillator),
    ``orbit_phase_shift``; ``"zero_one"`` ``zero_one`` (per oscillator) and
    ``zero_one_status``.

    ``status`` covers the nominal and twin solves (which ``"orbit"`` shares); the
    separate solves of ``"lyapunov"`` and ``"zero_one"`` have their own status, and a
    failure there sets only their own output to NaN.

    It is :func:`twin_pass` of :func:`nominal_pass`; a sweep runs the two passes
    separately (same results, bit for bit), so that it can order the points of the
    second pass by the cost of the first.
    """
    return twin_pass(params, nominal_pass(params, protocol, numerics), protocol, numerics)
