"""Benettin's method for the largest Lyapunov exponent: the renormalisation core, and
:func:`lyapunov_exponent` for any smooth diffrax ODE.

G. Benettin, L. Galgani, A. Giorgilli and J.-M. Strelcyn, *Lyapunov characteristic
exponents for smooth dynamical systems and for Hamiltonian systems; a method for
computing all of them*, Meccanica 15 (1980) 9-30.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import diffrax
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from jaxtyping import Array, ArrayLike, Float, PyTree

from ..numerics import AbstractWrappingSolver, invalidate_fsal, is_real_number, rk_step

__all__ = [
    "DEFAULT_LYAPUNOV_DURATION",
    "DEFAULT_LYAPUNOV_TOL",
    "DEFAULT_SEPARATION",
    "benettin_exponent",
    "benettin_init",
    "benettin_renormalise",
    "lyapunov_exponent",
]

#: Default initial separation of Benettin's method, per dtype: 1e-6 in float64, four
#: orders above the solve's ``atol``. The step-size control holds each step's local
#: error to the tolerance, not to a fraction of the separation: at ``1e-8`` a flow that
#: settles on an equilibrium, where the steps grow long, got its exponent 6 % off (a
#: damped mass in steady sliding, -0.0938 against the analytic -0.1 s-1, -0.09999 at
#: ``1e-6``); the exponents of the paper's regular points are the same to 1e-5 s-1.
DEFAULT_SEPARATION: dict[str, float] = {"float64": 1e-6, "float32": 1e-3}
#: Default tolerances of the Benettin solve, per dtype: tighter than the twin test's
#: ``1e-8``, so that the local error of each step stays far below the separation.
#: (Measured over 300 s with ``d0 = 1e-8``: the regular points of the paper's Figs. 9-11
#: give ``|lambda| <= 0.0043 s-1`` at both ``1e-8`` and ``1e-10``; the chaotic point of
#: Fig. 7 gives 0.067 and 0.062 s-1, finite-time exponents of two trajectories that
#: separate; ``1e-8`` costs 0.72 times as much, see ``benchmarks/indicators.py``.)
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


class _BenettinSolver(AbstractWrappingSolver):
    """A diffrax solver on a pair ``(2, n)`` that renormalises ``y[1]`` at step ends."""

    solver: diffrax.AbstractAdaptiveSolver
    renormalisation: Float[Array, ""]
    separation: Float[Array, ""]
    transient: Float[Array, ""]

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


def lyapunov_exponent(
    vector_field: Callable[[Any, Array, Any], Array],
    y0: ArrayLike,
    args: PyTree = None,
    *,
    t_transient: ArrayLike,
    t_end: ArrayLike,
    renormalisation: ArrayLike = 1.0,
    separation: ArrayLike = 1e-6,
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
    ``y0`` is a 1-D array. Returns a scalar [1/time]. The default ``separation = 1e-6``
    lies four orders above ``atol``, as the step-size control holds the local error to
    the tolerance, not to the separation (at ``1e-8`` a damped oscillator's
    ``-zeta omega = -1`` came out -1.024; -1.003 now).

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
    static = {k: float(v) for k, v in static.items() if is_real_number(v)}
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
