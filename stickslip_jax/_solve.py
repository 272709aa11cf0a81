"""Single-trajectory solves inside diffrax: the sticking projection and in-loop monitors.

The regularised system of :class:`~stickslip_jax.Regularisation` is integrated by an
explicit adaptive Runge-Kutta method of diffrax, wrapped in :class:`ProjectedSolver`:
after every step the wrapper projects the state onto the sticking manifold and updates
a *monitor*, a small accumulator carried in the solver state (diffrax keeps the previous
solver state when a step is rejected, so only accepted steps are accumulated). The
indicators are therefore reductions accumulated inside the solver loop: no trajectory
is stored, memory does not grow with the time horizon.

The state ``y`` is a dict ``{"q": (C, 4), "stuck": (C, 2)}`` for ``C`` copies of the
system integrated together (``C = 1`` for the nominal pass, ``C = 2`` for nominal plus
twin); ``q = (x1, x1', x2, x2')`` and ``stuck`` holds the stick flags as 0./1. floats
(their time derivative is zero; they change only in the projection).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, ClassVar

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
import optimistix as optx
from jaxtyping import Array, ArrayLike, Bool, Float, PyTree

from ._model import Params, spring_forces, vector_field

__all__ = [
    "AbstractMonitor",
    "DivergenceMonitor",
    "NullMonitor",
    "ProjectedSolver",
    "WindowMonitor",
    "hermite_extrema",
    "invalidate_fsal",
    "project_initial",
    "rk_step",
    "solve_copies",
    "straight_line_capable",
]


class Args(eqx.Module):
    """Everything the vector field, projection and monitors need (all traced)."""

    params: Params
    band: Float[ArrayLike, ""]
    t_window: Float[ArrayLike, ""]
    t_end: Float[ArrayLike, ""]


# --------------------------------------------------------------------------------------
# Vector field and projection
# --------------------------------------------------------------------------------------


def _vf(t, y, args: Args):
    del t
    dq = jax.vmap(vector_field, in_axes=(None, 0, 0, None))(
        args.params, y["q"], y["stuck"], args.band
    )
    return {"q": dq, "stuck": jnp.zeros_like(y["stuck"])}


def _positions(q: Float[Array, "C 4"]) -> Float[Array, "C 2"]:
    return q[:, 0::2]


def _velocities(q: Float[Array, "C 4"]) -> Float[Array, "C 2"]:
    return q[:, 1::2]


def _forces(params: Params, q: Float[Array, "C 4"]) -> Float[Array, "C 2"]:
    return jax.vmap(spring_forces, in_axes=(None, 0))(params, _positions(q))


def _can_hold(params: Params, force: Float[Array, "C 2"]) -> Bool[Array, "C 2"]:
    T0 = params.T0[None, :]
    return (jnp.abs(force) <= T0) & (T0 > 0)


def _set_velocities(q: Float[Array, "C 4"], v: Float[Array, "C 2"]) -> Float[Array, "C 4"]:
    return q.at[:, 1::2].set(v)


def project(args: Args, y0: dict, y1: dict) -> dict:
    """The sticking projection applied to the end of a step ``y0 -> y1``.

    A slipping mass whose relative velocity is inside the band (or changed sign during
    the step) and whose spring force the static friction can hold becomes stuck, with
    ``x_i' := v0``. A stuck mass stays stuck until it leaves the band, and is
    re-projected onto ``x_i' = v0`` while ``|F_i| <= T0i``.
    """
    params = args.params
    v0 = params.v0
    w0 = v0 - _velocities(y0["q"])
    v1 = _velocities(y1["q"])
    w1 = v0 - v1
    hold = _can_hold(params, _forces(params, y1["q"]))
    in_band = jnp.abs(w1) <= args.band
    crossed = w0 * w1 < 0
    was_stuck = y0["stuck"] > 0.5
    new_stick = ~was_stuck & (in_band | crossed) & hold
    stay_stuck = was_stuck & in_band
    stuck = new_stick | stay_stuck
    snap = new_stick | (stay_stuck & hold)
    q = _set_velocities(y1["q"], jnp.where(snap, v0, v1))
    return {"q": q, "stuck": stuck.astype(y1["stuck"].dtype)}


def project_initial(args: Args, y0: dict) -> dict:
    """Project an initial state: masses at belt speed whose force is held stick."""
    return project(args, y0, y0)


# --------------------------------------------------------------------------------------
# Monitors: reductions accumulated at every accepted step
# --------------------------------------------------------------------------------------


def hermite_extrema(
    p0: Float[Array, "*s"],
    p1: Float[Array, "*s"],
    m0: Float[Array, "*s"],
    m1: Float[Array, "*s"],
    h: Float[ArrayLike, ""],
) -> tuple[Float[Array, "*s"], Float[Array, "*s"]]:
    """Minimum and maximum over a step of the cubic Hermite interpolant.

    The interpolant matches values ``p0, p1`` and derivatives ``m0, m1`` at the ends of a
    step of length ``h``; its extrema are at the ends or at the real roots in ``(0, 1)``
    of its derivative (a quadratic in the normalised time). Accurate to ``O(h^4)``.
    """
    a = 6 * p0 + 3 * h * m0 - 6 * p1 + 3 * h * m1
    b = -6 * p0 - 4 * h * m0 + 6 * p1 - 2 * h * m1
    c = h * m0
    disc = b * b - 4 * a * c
    sq = jnp.sqrt(jnp.maximum(disc, 0))
    # Numerically stable roots; degenerate (linear) case handled by the second form.
    qq = -0.5 * (b + jnp.where(b >= 0, sq, -sq))
    safe_a = jnp.where(a == 0, 1, a)
    safe_qq = jnp.where(qq == 0, 1, qq)
    r1 = jnp.where(a == 0, jnp.where(b == 0, -1, -c / jnp.where(b == 0, 1, b)), qq / safe_a)
    r2 = jnp.where(qq == 0, -1, c / safe_qq)

    def value(s):
        s2 = s * s
        s3 = s2 * s
        return (
            (2 * s3 - 3 * s2 + 1) * p0
            + (s3 - 2 * s2 + s) * h * m0
            + (-2 * s3 + 3 * s2) * p1
            + (s3 - s2) * h * m1
        )

    lo = jnp.minimum(p0, p1)
    hi = jnp.maximum(p0, p1)
    for r in (r1, r2):
        inside = (disc >= 0) & (r > 0) & (r < 1)
        val = value(jnp.clip(r, 0, 1))
        lo = jnp.where(inside, jnp.minimum(lo, val), lo)
        hi = jnp.where(inside, jnp.maximum(hi, val), hi)
    return lo, hi


class AbstractMonitor(eqx.Module):
    """A reduction accumulated over the accepted steps of a solve.

    ``init`` builds the accumulator from the (projected) initial state; ``update`` folds
    in one accepted step ``[t0, t1]`` with its start ``y0``, its raw end ``y1_raw``
    (before the projection) and its projected end ``y1``. The optional hook
    ``adjust_state`` may then modify the projected end state (e.g. the renormalisation
    of a separation in Benettin's method); by default it is the identity.
    """

    @abc.abstractmethod
    def init(self, t0: ArrayLike, y0: dict, args: Args) -> PyTree[Array]:
        """The accumulator at the start of the solve."""

    @abc.abstractmethod
    def update(
        self,
        acc: PyTree[Array],
        t0: ArrayLike,
        t1: ArrayLike,
        y0: dict,
        y1_raw: dict,
        y1: dict,
        args: Args,
    ) -> PyTree[Array]:
        """The accumulator after the step ``[t0, t1]``."""

    def adjust_state(
        self, acc: PyTree[Array], t0: ArrayLike, t1: ArrayLike, y1: dict, args: Args
    ) -> tuple[PyTree[Array], dict]:
        """Optionally modify the projected end ``y1`` of a step (after ``update``).

        Returns the (possibly updated) accumulator and end state; the default returns
        both unchanged. A modified state invalidates the solver's FSAL cache.
        """
        del t0, t1, args
        return acc, y1


class NullMonitor(AbstractMonitor):
    """Accumulates nothing (used by :func:`~stickslip_jax.simulate`)."""

    def init(self, t0, y0, args):
        return ()

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        return ()


class WindowMonitor(AbstractMonitor):
    """Extrema of ``x_i`` and stick-interval statistics over the analysis window.

    Accumulator (arrays of shape ``(2,)``, one entry per mass, copy 0 only):

    - ``xmin``, ``xmax``: extrema of ``x_i`` over ``[t_window, t_end]`` from the cubic
      Hermite interpolant of each step (positions and velocities at both ends).
    - ``start``: start of the current stick interval (linear interpolation of ``w_i``
      at the sign change; the step end otherwise).
    - ``pending``: break-away time of the current interval, where ``|F_i| - T0i``
      crossed zero (linear interpolation in the step); ``inf`` while held.
    - ``longest``, ``count``, ``total``: longest interval, number of intervals and total
      stuck time, each counting only the part of an interval inside the window.
    """

    def init(self, t0, y0, args):
        stuck = y0["stuck"][0] > 0.5
        dtype = y0["q"].dtype
        inf = jnp.full((2,), jnp.inf, dtype)
        return {
            "xmin": inf,
            "xmax": -inf,
            "start": jnp.where(stuck, jnp.asarray(t0, dtype), inf),
            "pending": inf,
            "longest": jnp.zeros((2,), dtype),
            "count": jnp.zeros((2,), jnp.int32),
            "total": jnp.zeros((2,), dtype),
        }

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        params = args.params
        h = t1 - t0
        q0, q1 = y0["q"][0], y1["q"][0]
        x0, x1 = q0[0::2], q1[0::2]
        u0, u1 = q0[1::2], q1[1::2]
        in_window = t0 >= args.t_window
        lo, hi = hermite_extrema(x0, x1, u0, u1, h)
        xmin = jnp.where(in_window, jnp.minimum(acc["xmin"], lo), acc["xmin"])
        xmax = jnp.where(in_window, jnp.maximum(acc["xmax"], hi), acc["xmax"])

        T0 = params.T0
        g0 = jnp.abs(spring_forces(params, x0)) - T0
        g1 = jnp.abs(spring_forces(params, x1)) - T0
        s0 = y0["stuck"][0] > 0.5
        s1 = y1["stuck"][0] > 0.5
        # Break-away candidate while stuck.
        frac_g = jnp.clip(-g0 / jnp.where(g1 == g0, 1, g1 - g0), 0, 1)
        up = s0 & (g0 <= 0) & (g1 > 0)
        pending = jnp.where(up, t0 + h * frac_g, acc["pending"])
        pending = jnp.where(s0 & (g0 > 0) & ~jnp.isfinite(pending), t0, pending)
        pending = jnp.where(s1 & (g1 <= 0), jnp.inf, pending)
        # Entry into stick.
        w0 = params.v0 - u0
        w1 = params.v0 - y1_raw["q"][0][1::2]
        frac_w = jnp.clip(w0 / jnp.where(w0 == w1, 1, w0 - w1), 0, 1)
        t_enter = jnp.where(w0 * w1 < 0, t0 + h * frac_w, t1)
        entered = ~s0 & s1
        start = jnp.where(entered, t_enter, acc["start"])
        # Exit from stick: close the interval at the break-away time.
        exited = s0 & ~s1
        t_exit = jnp.where(jnp.isfinite(pending), pending, t0)
        length = _window_overlap(start, t_exit, args)
        longest = jnp.where(exited, jnp.maximum(acc["longest"], length), acc["longest"])
        count = acc["count"] + (exited & (length > 0)).astype(jnp.int32)
        total = acc["total"] + jnp.where(exited, length, 0)
        start = jnp.where(exited, jnp.inf, start)
        pending = jnp.where(exited, jnp.inf, pending)
        return {
            "xmin": xmin,
            "xmax": xmax,
            "start": start,
            "pending": pending,
            "longest": longest,
            "count": count,
            "total": total,
        }


def _window_overlap(start, end, args: Args):
    """Length of ``[start, end]`` inside the window, zero when disjoint or empty."""
    lo = jnp.maximum(start, args.t_window)
    hi = jnp.minimum(end, args.t_end)
    return jnp.where(jnp.isfinite(start), jnp.maximum(hi - lo, 0), 0)


def close_stick_statistics(acc: dict, y_final: dict, args: Args) -> dict:
    """Close a stick interval still open at the end of the solve (at ``t_end``)."""
    open_ = y_final["stuck"][0] > 0.5
    end = jnp.where(jnp.isfinite(acc["pending"]), acc["pending"], args.t_end)
    length = _window_overlap(acc["start"], end, args)
    length = jnp.where(open_, length, 0)
    return {
        "longest": jnp.maximum(acc["longest"], length),
        "count": acc["count"] + (length > 0).astype(jnp.int32),
        "total": acc["total"] + length,
    }


class DivergenceMonitor(AbstractMonitor):
    """Largest ``|x_i - x~_i|`` over the window between copy 0 and copy 1.

    From the cubic Hermite interpolant of the difference over each step.
    """

    def init(self, t0, y0, args):
        return jnp.zeros((2,), y0["q"].dtype)

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        d0 = y0["q"][0] - y0["q"][1]
        d1 = y1["q"][0] - y1["q"][1]
        lo, hi = hermite_extrema(d0[0::2], d1[0::2], d0[1::2], d1[1::2], t1 - t0)
        big = jnp.maximum(jnp.abs(lo), jnp.abs(hi))
        return jnp.where(t0 >= args.t_window, jnp.maximum(acc, big), acc)


# --------------------------------------------------------------------------------------
# The solver wrapper
# --------------------------------------------------------------------------------------


def _reset_fsal(inner_state, changed: Bool[ArrayLike, ""]):
    """Invalidate a first-same-as-last cache after the projection changed the state.

    diffrax's FSAL Runge-Kutta solvers carry ``(first_step, f1)``; setting
    ``first_step`` makes the next step re-evaluate its first stage.
    """
    if isinstance(inner_state, tuple) and len(inner_state) == 2:
        first_step, f1 = inner_state
        if isinstance(first_step, bool) or (
            isinstance(first_step, jax.Array) and first_step.dtype == jnp.bool_
        ):
            return jnp.asarray(first_step) | changed, f1
    if inner_state is None:
        return None
    raise NotImplementedError(
        f"ProjectedSolver cannot invalidate the solver state {type(inner_state)} of this "
        "solver; use an explicit diffrax Runge-Kutta solver (Tsit5, Dopri5, Dopri8, ...)."
    )


def invalidate_fsal(inner_state, changed: Bool[ArrayLike, ""]):
    """Invalidate the FSAL cache of the state *returned* by a diffrax RK step.

    ``AbstractRungeKutta.step`` returns ``first_step`` as the Python bool ``False``
    (an array only after the while loop carried it), which :func:`_reset_fsal` does not
    recognise; this version accepts both. Used after ``AbstractMonitor.adjust_state``.
    """
    if (
        isinstance(inner_state, tuple)
        and len(inner_state) == 2
        and (
            isinstance(inner_state[0], bool)
            or (isinstance(inner_state[0], jax.Array) and inner_state[0].dtype == jnp.bool_)
        )
    ):
        first_step, f1 = inner_state
        return jnp.asarray(first_step) | changed, f1
    return inner_state


def straight_line_capable(solver, terms, t0, t1, y0, args) -> bool:
    """Whether :func:`rk_step` may replace ``solver.step`` by straight-line stages.

    True for a diffrax explicit Runge-Kutta solver with one Butcher tableau that does
    not override ``step`` (Tsit5, Dopri5, Dopri8, Bosh3, Heun, ...), on a term whose
    vector field is not flagged expensive. Decided at trace time.
    """
    return (
        isinstance(solver, diffrax.AbstractERK)
        and isinstance(getattr(solver, "tableau", None), diffrax.ButcherTableau)
        and type(solver).step is diffrax.AbstractRungeKutta.step
        and not terms.is_vf_expensive(t0, t1, y0, args)
    )


def _combination(coeffs, ks: list, dtype) -> PyTree[Array]:
    """``sum_j coeffs[j] * ks[j]``, leaf by leaf, as one ``tensordot`` per leaf.

    A dot (as diffrax's own ``vector_tree_dot``) rather than a chain of scalar
    multiply-adds: XLA's CPU backend compiles such chains to code whose last bits differ
    between batch sizes (measured on an AVX-512 CPU: an even and an odd number of lanes
    disagree; with ``--xla_cpu_max_isa=AVX2`` they agree), so a point's result would
    depend on how many points share its batch. With the dot a point's result is
    independent of its batch, bit for bit, up to 256 points per batch on the CPU
    (``tests/test_batch.py``; see :func:`_q_norm` for larger batches).
    """
    return _stage_dot(coeffs, jtu.tree_map(lambda *leaves: jnp.stack(leaves), *ks), dtype)


def _stage_dot(coeffs, stacked: PyTree[Array], dtype) -> PyTree[Array]:
    """``sum_j coeffs[j] * stacked[j]`` leaf by leaf, for stages stacked on axis 0."""
    c = jnp.asarray(np.asarray(coeffs), dtype)
    return jtu.tree_map(
        lambda k: jnp.tensordot(c, k, axes=1, precision=jax.lax.Precision.HIGHEST), stacked
    )


def _straight_line_step(solver, terms, t0, t1, y0, args, solver_state, made_jump):
    """One step of ``solver`` (explicit RK, one tableau) with its stages written out.

    The same method as ``diffrax.AbstractRungeKutta.step`` (tableau, stage times,
    ``k_i = f_i dt``, error estimate ``sum b_err_i k_i``, dense output ``(y0, y1, k)``,
    first-same-as-last cache), but the stages are Python-unrolled straight-line code
    instead of diffrax's stage ``while_loop`` over a stage buffer, whose buffer copies
    dominate the cost of a small vmapped system on the CPU (benchmarks/RESULTS.md).
    With FSAL the first stage is re-evaluated only in the lanes whose cache is invalid
    (first step, jump, or a projection changed the state), so a lane never depends on
    its neighbours. Agrees with diffrax's step to rounding (tests/test_solve.py).
    """
    tab = solver.tableau
    fsal = bool(tab.fsal)
    dtype = jnp.result_type(*jtu.tree_leaves(y0))
    dt = t1 - t0
    control = terms.contr(t0, t1)

    def f(t, y):
        return terms.vf(t, y, args)

    def k_of(fv):
        return terms.prod(fv, control)

    def plus(y, inc):
        return jtu.tree_map(lambda a, b: a + b, y, inc)

    if fsal:
        first_step, f_cached = solver_state
        need = jnp.asarray(first_step) | jnp.asarray(made_jump)

        def fresh():
            f_new = f(t0, y0)
            return jtu.tree_map(lambda a, b: jnp.where(need, a, b), f_new, f_cached)

        f0 = jax.lax.cond(eqxi.unvmap_any(need), fresh, lambda: f_cached)
    else:
        f0 = f(t0, y0)
    ks = [k_of(f0)]
    yi, fi = y0, f0
    for a_row, ci in zip(tab.a_lower, tab.c, strict=True):
        yi = plus(y0, _combination(a_row, ks, dtype))
        ci = float(ci)
        ti = t1 if ci == 1 else t0 + ci * dt
        fi = f(ti, yi)
        ks.append(k_of(fi))
    k = jtu.tree_map(lambda *leaves: jnp.stack(leaves), *ks)  # all stages, stacked once
    y1 = yi if tab.ssal else plus(y0, _stage_dot(tab.b_sol, k, dtype))
    y_error = _stage_dot(tab.b_error, k, dtype)
    dense_info = dict(y0=y0, y1=y1, k=k)
    new_state = (jnp.asarray(False), fi) if fsal else None
    return y1, y_error, dense_info, new_state, diffrax.RESULTS.successful


def rk_step(solver, terms, t0, t1, y0, args, solver_state, made_jump):
    """``solver.step``, with straight-line stages where :func:`straight_line_capable`.

    Returns what ``solver.step`` returns: ``(y1, y_error, dense_info, solver_state,
    result)``.
    """
    if straight_line_capable(solver, terms, t0, t1, y0, args):
        return _straight_line_step(solver, terms, t0, t1, y0, args, solver_state, made_jump)
    return solver.step(terms, t0, t1, y0, args, solver_state, made_jump)


class _FrozenFlagsTerm(diffrax.AbstractTerm):
    """The ODE for ``q`` alone, with the stick flags held at their step-start values.

    The flags have zero time derivative (they change only in the projection), so
    integrating ``q`` with the flags frozen over a step is the same method as
    integrating the whole state, without the stage arithmetic on the flags.
    """

    term: diffrax.AbstractTerm
    stuck: Array

    def vf(self, t, y, args):
        return self.term.vf(t, {"q": y, "stuck": self.stuck}, args)["q"]

    def contr(self, t0, t1, **kwargs):
        return self.term.contr(t0, t1, **kwargs)

    def prod(self, vf, control):
        return self.term.prod(vf, control)

    def is_vf_expensive(self, t0, t1, y, args):
        return False


def _positions_velocities_step(solver, terms, t0, t1, y0, args, inner_state, made_jump):
    """A straight-line step of ``solver`` on ``y0["q"]``, the flags carried unchanged.

    Returns the full-state outputs of ``solver.step`` (zero error, stage derivatives and
    FSAL cache for the flags).
    """
    stuck = y0["stuck"]
    q_state = None if inner_state is None else (inner_state[0], inner_state[1]["q"])
    q1, q_err, dense, q_state, result = _straight_line_step(
        solver, _FrozenFlagsTerm(terms, stuck), t0, t1, y0["q"], args, q_state, made_jump
    )
    zeros = jnp.zeros_like(stuck)
    y1 = {"q": q1, "stuck": stuck}
    k = {"q": dense["k"], "stuck": jnp.zeros((dense["k"].shape[0], *stuck.shape), stuck.dtype)}
    new_state = None if q_state is None else (q_state[0], {"q": q_state[1], "stuck": zeros})
    return y1, {"q": q_err, "stuck": zeros}, dict(y0=y0, y1=y1, k=k), new_state, result


class ProjectedSolver(diffrax.AbstractAdaptiveSolver):
    """An explicit adaptive diffrax solver followed by the sticking projection.

    Each step makes one step of ``solver``, projects its end onto the sticking state
    (see :func:`project`), invalidates the solver's FSAL cache where the projection
    changed the state, and folds the step into ``monitor``. Error estimates, order and
    interpolation are those of ``solver``. For diffrax's explicit Runge-Kutta solvers
    (:func:`straight_line_capable`) the step is taken in straight-line code on the
    positions and velocities alone, the stick flags held over the step (their
    derivative is zero); any other solver's own ``step`` is used on the whole state.
    """

    solver: diffrax.AbstractAdaptiveSolver
    monitor: AbstractMonitor

    term_structure: ClassVar = diffrax.AbstractTerm

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.solver.interpolation_cls

    def order(self, terms):
        return self.solver.order(terms)

    def error_order(self, terms):
        return self.solver.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        return self.solver.init(terms, t0, t1, y0, args), self.monitor.init(t0, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        inner_state, acc = solver_state
        if straight_line_capable(self.solver, terms, t0, t1, y0, args):
            step = _positions_velocities_step(
                self.solver, terms, t0, t1, y0, args, inner_state, made_jump
            )
        else:
            step = self.solver.step(terms, t0, t1, y0, args, inner_state, made_jump)
        y1_raw, y_error, dense_info, inner_state, result = step
        y1 = project(args, y0, y1_raw)
        changed = jnp.any(y1["q"] != y1_raw["q"]) | jnp.any(y1["stuck"] != y1_raw["stuck"])
        inner_state = _reset_fsal(inner_state, changed)
        acc = self.monitor.update(acc, t0, t1, y0, y1_raw, y1, args)
        acc, y1_adjusted = self.monitor.adjust_state(acc, t0, t1, y1, args)
        adjusted = jnp.any(y1_adjusted["q"] != y1["q"]) | jnp.any(
            y1_adjusted["stuck"] != y1["stuck"]
        )
        inner_state = invalidate_fsal(inner_state, adjusted)
        y1 = y1_adjusted
        return y1, y_error, dense_info, (inner_state, acc), result

    def func(self, terms, t0, y0, args):
        return self.solver.func(terms, t0, y0, args)


def _q_norm(tree: dict) -> Array:
    """RMS norm over the continuous state only (the flags carry no error).

    A batch-size limit of bit-for-bit reproducibility lives here: from 4096 values
    (512 points per batch in the twin solve, 1024 in the nominal one) XLA's CPU
    backend hands this batched reduction to YNNPACK, whose summation order differs from
    its own, so step decisions, and through them results, change in the last bits
    (measured in benchmarks/RESULTS.md, section 0). Writing the sum out instead made odd batch sizes
    disagree (measured), so the default CPU chunks (128 points) stay below the limit;
    ``XLA_FLAGS=--xla_cpu_experimental_ynn_fusion_type=-LIBRARY_FUSION_TYPE_REDUCE``
    removes it.
    """
    return optx.rms_norm(tree["q"])


def _escaped(radius: float) -> Callable[..., Array]:
    def cond_fn(t, y, args, **kwargs):
        q = y["q"]
        return jnp.any(~jnp.isfinite(q)) | jnp.any(jnp.abs(q) > radius)

    return cond_fn


class SolveOutput(eqx.Module):
    """Final state, monitor accumulator and statistics of one solve."""

    y: dict
    acc: PyTree[Array]
    result: Array
    num_accepted_steps: Array
    ys: Any = None
    stuck_ts: Any = None


def solve_copies(
    q0: Float[Array, "C 4"],
    args: Args,
    *,
    solver: diffrax.AbstractAdaptiveSolver,
    monitor: AbstractMonitor,
    rtol: ArrayLike,
    atol: ArrayLike,
    max_steps: int,
    escape_radius: float,
    ts: Float[Array, " T"] | None = None,
    adjoint: diffrax.AbstractAdjoint | None = None,
) -> SolveOutput:
    """Integrate ``C`` copies of the regularised system from ``q0`` over ``[0, t_end]``.

    The step-size controller is diffrax's PID controller (integral gains by default) on
    the RMS norm of ``q``, clipped so that a step ends exactly at ``t_window``. Solver
    failures never raise: ``result`` holds the diffrax ``RESULTS`` value (as an integer).
    """
    dtype = q0.dtype
    y0 = {"q": q0, "stuck": jnp.zeros((q0.shape[0], 2), dtype)}
    y0 = project_initial(args, y0)
    t0 = jnp.zeros((), dtype)
    t1 = jnp.asarray(args.t_end, dtype)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=rtol, atol=atol, norm=_q_norm),
        step_ts=jnp.reshape(jnp.asarray(args.t_window, dtype), (1,)),
    )
    saveat = (
        diffrax.SaveAt(t1=True, solver_state=True)
        if ts is None
        else diffrax.SaveAt(ts=ts, solver_state=True)
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_vf),
        ProjectedSolver(solver, monitor),
        t0=t0,
        t1=t1,
        dt0=None,
        y0=y0,
        args=args,
        saveat=saveat,
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
        event=diffrax.Event(_escaped(escape_radius)),
        adjoint=diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint,
    )
    _, acc = sol.solver_state
    ys = sol.ys
    y_last = jtu.tree_map(lambda a: a[-1], ys)
    return SolveOutput(
        y=y_last,
        acc=acc,
        result=sol.result._value,
        num_accepted_steps=sol.stats["num_accepted_steps"],
        ys=None if ts is None else ys,
    )
