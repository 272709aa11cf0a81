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

A segment is its own ``lax.while_loop`` around the projected solver's ``step`` and the
controller's ``adapt_step_size``, the step of ``diffrax._integrate.loop`` for a solve
that saves only its end (the same operations in the same order), not one
``diffeqsolve`` per segment: diffrax's set-up, its saving and its checks around every
segment made the sweep's programs 1.65x as large before XLA's optimisation, and the
first call took 1.2-1.3x as long (benchmarks/RESULTS.md, section AA).
:func:`continue_lanes` is the segment of a batch of lanes, the program of ``jax.vmap``
of :func:`continue_segments` written out (the queue's form).
"""

from __future__ import annotations

import math

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from diffrax._term import WrapTerm
from jaxtyping import Array, ArrayLike, Float, PyTree

from ._controller import window_controller
from ._field import Args, project_initial, vector_field
from ._options import MAX_STEPS_LIMIT
from ._solver import AbstractMonitor, ProjectedSolver, SolveOutput, _q_norm, status_of

__all__ = [
    "SegmentState",
    "continue_lanes",
    "continue_segments",
    "finish_segments",
    "fresh_segments",
    "segment_steps_for",
]

#: ``SegmentState.code`` values: still running, done at ``t_end``, stopped by a failure.
RUNNING, DONE, FAILED = 0, 1, 2


def _okay(result: diffrax.RESULTS) -> Array:
    """diffrax's ``is_okay``: successful, or stopped by an event."""
    return (result == diffrax.RESULTS.successful) | (result == diffrax.RESULTS.event_occurred)


class _Loop(eqx.Module):
    """The carry of a segment's step loop (what ``diffrax._integrate.loop`` carries
    for a solve that saves only its end)."""

    t: Array
    tnext: Array
    y: dict
    solver_state: PyTree[Array]
    controller_state: PyTree[Array]
    made_jump: Array
    result: diffrax.RESULTS
    steps: Array
    accepted: Array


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
        return projected.init(terms, t0, t_end, y0, args), ctrl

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


class _How(eqx.Module):
    """How a segment steps (the keyword arguments of :func:`continue_segments`)."""

    steps: int = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    solver: diffrax.AbstractAdaptiveSolver
    monitor: AbstractMonitor
    rtol: ArrayLike
    atol: ArrayLike


def _parts(args: Args, how: _How, dtype):
    """A lane's term, projected solver, controller and error order. The term is wrapped
    as ``diffeqsolve`` wraps it for a forward solve (so, as there, the PID controller's
    first step is its fallback of 0.01, not its estimate for an ODETerm)."""
    terms = WrapTerm(diffrax.ODETerm(vector_field), 1)
    projected = ProjectedSolver(how.solver, how.monitor)
    controller = _inner_controller(args, how.rtol, how.atol, dtype)
    return terms, projected, controller, projected.error_order(terms)


def _started(state: SegmentState, args: Args, how: _How):
    """``(tnext, solver_state, controller_state)`` of a lane's first step, as
    ``diffeqsolve`` starts the solver and the controller (its initial step)."""
    dtype = state.t.dtype
    terms, projected, controller, error_order = _parts(args, how, dtype)
    t_end = jnp.asarray(args.t_end, dtype)
    tnext, ctrl = controller.init(
        terms, state.t, t_end, state.y, None, args, projected.func, error_order
    )
    tnext = jnp.minimum(tnext, t_end)
    solver_state = projected.init(terms, state.t, tnext, state.y, args)
    return tnext, solver_state, ctrl


def _resumed(state: SegmentState):
    return state.tnext, state.solver_state, state.controller_state


def _start_loop(state: SegmentState, tnext, solver_state, ctrl) -> _Loop:
    return _Loop(
        t=state.t,
        tnext=tnext,
        y=state.y,
        solver_state=solver_state,
        controller_state=ctrl,
        made_jump=jnp.asarray(False),
        result=diffrax.RESULTS.successful,
        steps=jnp.zeros((), jnp.int32),
        accepted=jnp.zeros((), jnp.int32),
    )


def _going(loop: _Loop, running: Array, args: Args) -> Array:
    """Whether a lane takes another step (before the segment's step limit)."""
    t_end = jnp.asarray(args.t_end, loop.t.dtype)
    return running & (loop.t < t_end) & (loop.result == diffrax.RESULTS.successful)


def _step(loop: _Loop, args: Args, how: _How, floor: Array) -> _Loop:
    """One step of a lane: ``diffrax._integrate.loop``'s step, without what it saves
    (``floor``: :func:`_clip_floor` of ``t_end``, computed once per segment)."""
    dtype = loop.t.dtype
    terms, projected, controller, error_order = _parts(args, how, dtype)
    t_end = jnp.asarray(args.t_end, dtype)
    y1, y_error, _, solver_state, solver_result = projected.step(
        terms, loop.t, loop.tnext, loop.y, args, loop.solver_state, loop.made_jump
    )
    y_error = jtu.tree_map(lambda e: jnp.where(jnp.isnan(e), jnp.inf, e), y_error)
    keep, tprev, tnext, made_jump, ctrl, controller_result = controller.adapt_step_size(
        loop.t,
        loop.tnext,
        loop.y,
        y1,
        args,
        y_error,
        error_order,
        loop.controller_state,
    )
    tprev = jnp.minimum(tprev, t_end)
    clipped = jnp.where(keep, t_end, tprev + 0.5 * (t_end - tprev))
    tnext = jnp.where(tnext > floor, clipped, tnext)
    solver_result = diffrax.RESULTS.where(keep, solver_result, diffrax.RESULTS.successful)
    result = diffrax.RESULTS.where(_okay(loop.result), solver_result, loop.result)
    result = diffrax.RESULTS.where(_okay(result), controller_result, result)
    return _Loop(
        t=tprev,
        tnext=tnext,
        y=_where(keep, y1, loop.y),
        solver_state=_where(keep, solver_state, loop.solver_state),
        controller_state=ctrl,
        made_jump=jnp.where(keep, made_jump, loop.made_jump),
        result=result,
        steps=loop.steps + 1,
        accepted=loop.accepted + jnp.where(keep, 1, 0).astype(jnp.int32),
    )


def _ended(state: SegmentState, running: Array, loop: _Loop, args: Args, how: _How):
    """The state after a segment's loop (a finished solve only changes its ``fresh``)."""
    paused = _going(loop, running, args)
    total = state.steps + loop.steps
    exhausted = paused & (total >= how.max_steps)
    ok = loop.result == diffrax.RESULTS.successful
    code = jnp.where(paused & ~exhausted, RUNNING, jnp.where(ok & ~paused, DONE, FAILED))
    result = diffrax.RESULTS.where(exhausted, diffrax.RESULTS.max_steps_reached, loop.result)
    return SegmentState(
        t=loop.t,
        tnext=loop.tnext,
        y=loop.y,
        solver_state=loop.solver_state,
        controller_state=loop.controller_state,
        steps=total,
        accepted=state.accepted + loop.accepted,
        code=jnp.where(running, code, state.code).astype(jnp.int8),
        result=diffrax.RESULTS.where(running, result, state.result),
        fresh=state.fresh & ~running,
    )


def _how(steps, max_steps, solver, monitor, rtol, atol) -> _How:
    if not 0 < max_steps <= MAX_STEPS_LIMIT:
        raise ValueError(f"`max_steps` must lie in 1 .. 2**31 - 1, got {max_steps}.")
    if max_steps % steps:
        raise ValueError(f"`steps` ({steps}) must divide `max_steps` ({max_steps}).")
    return _How(steps, max_steps, solver, monitor, rtol, atol)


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
    that runs out of its budget stops where the solve in one piece does. One solve;
    :func:`continue_lanes` is the same for a batch, as ``jax.vmap`` of this would be.
    """
    how = _how(steps, max_steps, solver, monitor, rtol, atol)
    # A finished solve is left as it is: it takes no step, and only its code, result
    # and ``fresh`` are selected (not every leaf of its state).
    running = state.code == RUNNING
    # The first segment starts the solver and the controller as ``diffeqsolve`` does;
    # under ``vmap``, a lane's start is computed only in the segments where some lane
    # starts.
    starting = state.fresh & running

    def started():
        return _where(starting, _started(state, args, how), _resumed(state))

    tnext, solver_state, ctrl = jax.lax.cond(
        eqxi.unvmap_any(starting), started, lambda: _resumed(state)
    )
    floor = _clip_floor(jnp.asarray(args.t_end, state.t.dtype))
    loop = jax.lax.while_loop(
        lambda loop: _going(loop, running, args) & (loop.steps < steps),
        lambda loop: _step(loop, args, how, floor),
        _start_loop(state, tnext, solver_state, ctrl),
    )
    return _ended(state, running, loop, args, how)


def _lanes_where(pick: Array, new, old):
    """``new``'s lanes where ``pick`` (one flag per lane, the leading axis), else
    ``old``'s, leaf by leaf (the select of a vmapped ``jnp.where``)."""
    return jtu.tree_map(
        lambda a, b: jnp.where(pick.reshape(-1, *(1,) * (a.ndim - 1)), a, b), new, old
    )


def continue_lanes(
    states: SegmentState,
    args: Args,
    *,
    steps: int,
    max_steps: int,
    solver: diffrax.AbstractAdaptiveSolver,
    monitor: AbstractMonitor,
    rtol: ArrayLike,
    atol: ArrayLike,
) -> SegmentState:
    """:func:`continue_segments` of every lane of a batch (``states`` and ``args`` with
    a leading lane axis): the same program as ``jax.vmap`` of it, written out.

    The step loop runs while any lane steps, and a lane that does not keeps its state
    (the select that ``vmap`` of a ``while_loop`` puts into its body). Written out, the
    step is traced and batched once; ``vmap`` of a ``while_loop`` batches its body up to
    three times, to find which of its values are batched (a segment of 128 lanes of
    the paper's section traced in 0.19x the time; XLA compiles the same program:
    benchmarks/RESULTS.md, section AB).
    """
    how = _how(steps, max_steps, solver, monitor, rtol, atol)
    running = states.code == RUNNING
    starting = states.fresh & running

    def started():
        new = jax.vmap(lambda s, a: _started(s, a, how))(states, args)
        return _lanes_where(starting, new, jax.vmap(_resumed)(states))

    tnext, solver_state, ctrl = jax.lax.cond(
        jnp.any(starting), started, lambda: jax.vmap(_resumed)(states)
    )
    loop = jax.vmap(_start_loop)(states, tnext, solver_state, ctrl)
    floor = jax.vmap(lambda a: _clip_floor(jnp.asarray(a.t_end, states.t.dtype)))(args)

    def stepping(loop: _Loop) -> Array:
        return jax.vmap(_going)(loop, running, args) & (loop.steps < steps)

    def body(loop: _Loop) -> _Loop:
        new = jax.vmap(lambda lp, a, f: _step(lp, a, how, f))(loop, args, floor)
        return _lanes_where(stepping(loop), new, loop)

    loop = jax.lax.while_loop(lambda loop: jnp.any(stepping(loop)), body, loop)
    return jax.vmap(lambda s, r, lp, a: _ended(s, r, lp, a, how))(states, running, loop, args)


def finish_segments(state: SegmentState) -> SolveOutput:
    """The :class:`~stickslip_jax.numerics.SolveOutput` of a finished solve."""
    _, acc = state.solver_state
    return SolveOutput(
        y=state.y,
        acc=acc,
        status=status_of(state.result, state.y["q"]),
        num_accepted_steps=state.accepted,
    )
