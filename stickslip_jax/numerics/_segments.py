"""A solve in segments: stop after a number of steps, resume exactly where it stopped.

:func:`fresh_segments` is the state of a solve of
:func:`~stickslip_jax.numerics.solve_copies` before its first step, and
:func:`continue_segments` takes up to ``steps`` more steps from such a state; the first
segment initialises the solver and the step-size controller as diffrax does (the same
initial step). Everything that diffrax's loop carries from one step to the next is in
the state (time, end of the next step, state, FSAL cache and monitor accumulator,
controller state, step counts), so a solve cut into segments of any length takes the
same steps and gives the same result, bit for bit, as the solve in one piece
(``tests/test_queue.py``). A batch whose lanes finish at different times can then give a
finished lane the next solve of a queue (:func:`~stickslip_jax.numerics.queued_solves`)
instead of letting it wait for the slowest.
"""

from __future__ import annotations

import math
from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from jaxtyping import Array, ArrayLike, Float, PyTree

from ._controller import AbstractWrappingController, window_controller
from ._field import Args, project_initial, vector_field
from ._solver import AbstractMonitor, ProjectedSolver, SolveOutput, _q_norm, status_of

__all__ = [
    "SegmentState",
    "continue_segments",
    "finish_segments",
    "fresh_segments",
    "segment_steps_for",
]

#: ``SegmentState.code`` values: still running, done at ``t_end``, stopped by a failure.
RUNNING, DONE, FAILED = 0, 1, 2


class _ResumingController(AbstractWrappingController):
    """A step-size controller that starts a fresh solve or resumes a paused one.

    diffrax does not return the end ``tnext`` of the step it would take next, and
    resuming from ``t0 + dt0`` would not give the same float; so this wrapper applies
    diffrax's own clipping to the end of the solve after each step (idempotent, so
    diffrax's second application changes nothing) and keeps the result in its state.
    ``init`` gives the wrapped controller's first step where ``fresh``, else the paused
    solve's ``tnext`` and ``state``.
    """

    controller: diffrax.AbstractAdaptiveStepSizeController
    t_end: Array
    t_floor: Array
    fresh: Array
    tnext: Array
    state: PyTree[Array]

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        tnext, state = self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)
        started = (state, jnp.minimum(tnext, t1))
        tnext = jnp.where(self.fresh, tnext, self.tnext)
        return tnext, _where(self.fresh, started, self.state)

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, state):
        inner, _ = state
        keep, tprev, tnext, made_jump, inner, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, inner
        )
        # diffrax's bookkeeping after the controller (``_integrate._clip_to_end``).
        t_end = self.t_end
        tprev = jnp.minimum(tprev, t_end)
        clipped = jnp.where(keep, t_end, tprev + 0.5 * (t_end - tprev))
        tnext = jnp.where(tnext > self.t_floor, clipped, tnext)
        return keep, tprev, tnext, made_jump, (inner, tnext), result


class _ResumingSolver(diffrax.AbstractAdaptiveSolver):
    """A :class:`ProjectedSolver` whose ``init`` gives a paused solve's ``state``
    unless ``fresh``; everything else is the projected solver's."""

    projected: ProjectedSolver
    fresh: Array
    state: PyTree[Array]

    term_structure: ClassVar = diffrax.AbstractTerm

    @property
    def interpolation_cls(self):  # pyright: ignore
        return self.projected.interpolation_cls

    def order(self, terms):
        return self.projected.order(terms)

    def error_order(self, terms):
        return self.projected.error_order(terms)

    def init(self, terms, t0, t1, y0, args):
        return _where(self.fresh, self.projected.init(terms, t0, t1, y0, args), self.state)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        return self.projected.step(terms, t0, t1, y0, args, solver_state, made_jump)

    def func(self, terms, t0, y0, args):
        return self.projected.func(terms, t0, y0, args)


def _clip_floor(t_end: Array) -> Array:
    """100 ULP below ``t_end > 0``, where diffrax rounds the end of a step up to
    ``t_end`` (its 100 ``prevbefore``): for a positive float, the float 100 below in
    the order of its bit patterns."""
    integer = jnp.int64 if t_end.dtype == jnp.float64 else jnp.int32
    bits = jax.lax.bitcast_convert_type(t_end, integer)
    return jax.lax.bitcast_convert_type(bits - 100, t_end.dtype)


def _where(mask, a, b):
    return jtu.tree_map(lambda x, y: jnp.where(mask, x, y), a, b)


class SegmentState(eqx.Module):
    """Where a solve stands between two segments (one solve; vmap for a batch).

    ``t`` and ``tnext``: the start and the end of the next step to try; ``y``: the state
    at ``t``; ``solver_state``: the projected solver's (FSAL cache, monitor
    accumulator); ``controller_state``; ``steps`` and ``accepted``: steps tried and
    accepted so far; ``code``: ``RUNNING``, ``DONE`` (at ``t_end``) or ``FAILED``, with
    diffrax's ``result``; ``fresh``: no step taken yet (the solver and controller
    states are placeholders, initialised by the first segment as diffrax does).
    """

    t: Array
    tnext: Array
    y: dict
    solver_state: PyTree[Array]
    controller_state: PyTree[Array]
    steps: Array
    accepted: Array
    code: Array
    result: diffrax.RESULTS
    fresh: Array


def segment_steps_for(max_steps: int, steps: int) -> int:
    """The largest divisor of ``max_steps`` not above ``steps``: segments of that length
    spend the step budget exactly (a solve stops at ``max_steps`` steps as in one
    piece)."""
    best = 1
    for d in range(1, math.isqrt(max_steps) + 1):
        if max_steps % d == 0:
            for c in (d, max_steps // d):
                if c <= steps:
                    best = max(best, c)
    return best


def _inner_controller(args: Args, rtol, atol, dtype):
    """``solve_copies``'s step-size controller."""
    return window_controller(args, rtol, atol, _q_norm, dtype)


def fresh_segments(
    q0: Float[Array, "C 2n"],
    args: Args,
    *,
    solver: diffrax.AbstractAdaptiveSolver,
    monitor: AbstractMonitor,
    rtol: ArrayLike,
    atol: ArrayLike,
) -> SegmentState:
    """The state of ``solve_copies(q0, args, ...)`` before its first step (no step is
    computed here: the first segment initialises the solver as diffrax does)."""
    dtype = q0.dtype
    n = q0.shape[1] // 2
    t0 = jnp.zeros((), dtype)
    y0 = project_initial(args, t0, {"q": q0, "stuck": jnp.zeros((q0.shape[0], n), dtype)})
    t_end = jnp.asarray(args.t_end, dtype)
    terms = diffrax.ODETerm(vector_field)
    projected = ProjectedSolver(solver, monitor)
    inner = _inner_controller(args, rtol, atol, dtype)

    def shapes():
        ctrl = inner.init(terms, t0, t_end, y0, None, args, projected.func, 1)[1]
        return projected.init(terms, t0, t_end, y0, args), (ctrl, t0)

    solver_state, controller_state = jtu.tree_map(
        lambda s: jnp.zeros(s.shape, s.dtype), jax.eval_shape(shapes)
    )
    zero = jnp.zeros((), jnp.int32)
    return SegmentState(
        t=t0,
        tnext=t0,
        y=y0,
        solver_state=solver_state,
        controller_state=controller_state,
        steps=zero,
        accepted=zero,
        code=jnp.asarray(RUNNING, jnp.int8),
        result=diffrax.RESULTS.successful,
        fresh=jnp.asarray(True),
    )


def continue_segments(
    state: SegmentState,
    args: Args,
    *,
    steps: int,
    max_steps: int,
    solver: diffrax.AbstractAdaptiveSolver,
    monitor: AbstractMonitor,
    rtol: ArrayLike,
    atol: ArrayLike,
) -> SegmentState:
    """Up to ``steps`` more steps of a running solve (a finished one is left as it is).

    ``steps`` must divide ``max_steps`` (:func:`segment_steps_for`), so that a solve
    that runs out of its budget stops where the solve in one piece does.
    """
    if max_steps % steps:
        raise ValueError(f"`steps` ({steps}) must divide `max_steps` ({max_steps}).")
    dtype = state.t.dtype
    running = state.code == RUNNING
    t_end = jnp.asarray(args.t_end, dtype)
    # A finished solve starts at its end: diffrax takes no step there.
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        _ResumingSolver(ProjectedSolver(solver, monitor), state.fresh, state.solver_state),
        t0=jnp.where(running, state.t, t_end),
        t1=t_end,
        dt0=None,
        y0=state.y,
        args=args,
        saveat=diffrax.SaveAt(t1=True, solver_state=True, controller_state=True),
        stepsize_controller=_ResumingController(
            _inner_controller(args, rtol, atol, dtype),
            t_end,
            _clip_floor(t_end),
            state.fresh,
            state.tnext,
            state.controller_state,
        ),
        max_steps=steps,
        throw=False,
    )
    ok = sol.result == diffrax.RESULTS.successful
    paused = sol.result == diffrax.RESULTS.max_steps_reached
    total = state.steps + sol.stats["num_steps"]
    exhausted = paused & (total >= max_steps)
    code = jnp.where(ok, DONE, jnp.where(paused & ~exhausted, RUNNING, FAILED))
    _, tnext = sol.controller_state
    new = SegmentState(
        t=sol.ts[-1],
        tnext=tnext,
        y=jtu.tree_map(lambda a: a[-1], sol.ys),
        solver_state=sol.solver_state,
        controller_state=sol.controller_state,
        steps=total,
        accepted=state.accepted + sol.stats["num_accepted_steps"],
        code=code.astype(jnp.int8),
        result=diffrax.RESULTS.where(paused & ~exhausted, diffrax.RESULTS.successful, sol.result),
        fresh=jnp.asarray(False),
    )
    return _where(running, new, state)


def finish_segments(state: SegmentState) -> SolveOutput:
    """The :class:`~stickslip_jax.numerics.SolveOutput` of a finished solve."""
    _, acc = state.solver_state
    return SolveOutput(
        y=state.y,
        acc=acc,
        status=status_of(state.result, state.y["q"]),
        num_accepted_steps=state.accepted,
    )
