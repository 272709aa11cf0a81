"""Solve -> reductions: the paper's indicators for one parameter point.

Two solves per point (paper, sections 3-5):

1. the nominal trajectory, accumulating the extrema of ``x_i`` over the analysis
   window (characteristic amplitudes ``A_i``, eq. after (2)) and the stick intervals
   (eq. (4));
2. nominal and twin together, the twin's initial positions shifted by
   ``perturbation * A_i``, accumulating ``max |x_i - x~_i|`` over the window.

Then ``D_i = max|x_i - x~_i| / A_i``, chaotic when ``D_i > alpha`` (eq. (6)), the
stick classes and condition (5) ``v0 max dt_st,i > delta A_i``.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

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
    "status_of",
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
    """

    solver: diffrax.AbstractAdaptiveSolver
    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    max_steps: int = eqx.field(static=True)
    regularisation: Regularisation
    escape_radius: float = eqx.field(static=True)
    twin_components: tuple[int, ...] = eqx.field(static=True)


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


def _solve(q0, args, numerics: Numerics, monitor):
    return solve_copies(
        q0,
        args,
        solver=numerics.solver,
        monitor=monitor,
        rtol=numerics.rtol,
        atol=numerics.atol,
        max_steps=numerics.max_steps,
        escape_radius=numerics.escape_radius,
    )


def _safe_ratio(num, den):
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1), jnp.where(num > 0, jnp.inf, 0))


def classify_point(params: Params, protocol: Protocol, numerics: Numerics) -> dict[str, Array]:
    """All indicators of one parameter point (vmap this over a batch).

    Returns a dict of arrays: per oscillator (shape ``(2,)``) ``amplitude``,
    ``divergence``, ``chaotic``, ``max_stick_time``, ``stick_count``,
    ``stick_fraction``, ``stick_class``, ``brief_stick``; per point ``hyperchaotic``,
    ``status``, ``n_steps``.
    """
    args = make_args(params, protocol, numerics)
    q0 = protocol.y0
    nominal = _solve(q0[None], args, numerics, WindowMonitor())
    acc = nominal.acc
    amplitude = 0.5 * (acc["xmax"] - acc["xmin"])
    sticks = close_stick_statistics(acc, nominal.y, args)

    # Twin: shift the chosen components by perturbation * A_i of their oscillator.
    shift = jnp.zeros((4,), q0.dtype)
    for j in numerics.twin_components:
        shift = shift.at[j].set(protocol.perturbation * amplitude[j // 2])
    shift = jnp.where(jnp.isfinite(shift), shift, 0)
    pair = jnp.stack([q0, q0 + shift])
    twin = _solve(pair, args, numerics, DivergenceMonitor())

    divergence = _safe_ratio(twin.acc, amplitude)
    chaotic = divergence > protocol.alpha
    longest = sticks["longest"]
    window = protocol.t_end - protocol.t_transient
    stick_class = jnp.where(
        sticks["count"] > 0,
        1 + sum((longest >= e).astype(jnp.int8) for e in STICK_CLASS_EDGES),
        0,
    ).astype(jnp.int8)
    brief = (sticks["count"] > 0) & (params.v0 * longest > protocol.delta * amplitude)

    s1, s2 = status_of(nominal), status_of(twin)
    status = jnp.where(s1 != 0, s1, s2)
    failed = status != 0
    nan = jnp.asarray(jnp.nan, q0.dtype)

    def fl(a):
        return jnp.where(failed, nan, a)

    def flag(a):
        return jnp.where(failed, False, a).astype(jnp.int8)

    return {
        "amplitude": fl(amplitude),
        "divergence": fl(divergence),
        "chaotic": flag(chaotic),
        "max_stick_time": fl(longest),
        "stick_count": jnp.where(failed, 0, sticks["count"]).astype(jnp.int32),
        "stick_fraction": fl(sticks["total"] / window),
        "stick_class": jnp.where(failed, 0, stick_class).astype(jnp.int8),
        "brief_stick": flag(brief),
        "hyperchaotic": flag(chaotic[0] & chaotic[1]),
        "status": status,
        "n_steps": (nominal.num_accepted_steps + twin.num_accepted_steps).astype(jnp.int32),
    }
