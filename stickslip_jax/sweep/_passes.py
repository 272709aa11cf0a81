"""The batch functions of ``classify_grid``'s two passes: a queue of solves, or chunks.

Two forms of the same computation (results identical, bit for bit):

- **a queue** (:data:`CLASSIFY_QUEUED`, the default, ``Execution(queue=True)``):
  :func:`nominal_queue` and
  :func:`twin_queue` take a :class:`QueueBatch` of up to ``P`` points and solve them on
  ``lanes`` lanes, each lane taking the next point of the queue as soon as its solve is
  done (:func:`~stickslip_jax.numerics.queued_solves`: the solves run in segments of
  :data:`SEGMENT_STEPS` steps and resume exactly). The parts before and after the
  solve (initial states, reductions, the other indicators' own computations) are
  vmapped as in the chunked form, over all the queue's points at once or, where they
  hold a loop (an indicator's own solve), over one chunk of ``lanes`` points at a time;
- **chunks** (:data:`CLASSIFY`, ``queue=False``): :func:`nominal_batch` and
  :func:`twin_batch` vmap :func:`~stickslip_jax.indicators.nominal_pass` /
  :func:`~stickslip_jax.indicators.twin_pass` over a chunk of points; a chunk's lanes
  all wait for its slowest point (lane utilisation 0.75 in the nominal pass of the
  paper's section, 0.83 in the sorted twin pass; the queue's 0.97 and 0.98).

A twin solve sampled at given times (an indicator's ``twin_times``, e.g. the orbit test)
cannot be cut into segments; such a sweep uses the chunks (:func:`classify_batch`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from jax.extend.core import subjaxprs
from jaxtyping import Array

from ..indicators import (
    nominal_monitor,
    nominal_outputs,
    nominal_pass,
    nominal_start,
    twin_outputs,
    twin_pass,
    twin_start,
    twin_times,
    uses_twin,
)
from ..models import with_parameters
from ..monitors import DivergenceMonitor
from ..numerics import (
    finish_segments,
    fresh_segments,
    queued_solves,
    segment_steps_for,
)

__all__ = [
    "CLASSIFY",
    "CLASSIFY_QUEUED",
    "SEGMENT_STEPS",
    "QueueBatch",
    "TwoPassBatch",
    "classify_batch",
    "nominal_batch",
    "nominal_queue",
    "twin_batch",
    "twin_queue",
]

#: Steps per segment of a queued solve (at most; the largest divisor of ``max_steps``
#: not above it). A lane whose solve ends inside a segment waits for the segment's end
#: (about half a segment per solve, 1 % of the section's 2700-step solves), and every
#: segment re-enters diffrax's loop (its initial evaluations). On the paper's section
#: segments of 32 / 64 / 128 / 256 steps took 4.73 / 4.60 / 4.70 / 5.23 s, and 256 lanes
#: instead of 128 were slower (benchmarks/RESULTS.md, section T).
SEGMENT_STEPS: int = 64


@dataclasses.dataclass(frozen=True)
class TwoPassBatch:
    """A sweep in two passes over the same points, the second ordered by the first.

    - ``first``: ``(batch, template, protocol, numerics) -> outputs`` (leading axis
      the points).
    - ``second``: the same with ``batch`` also holding the first pass's outputs.
    - ``order_by``: the output of ``first`` (an integer cost, e.g. step counts) by
      which the points of a group of chunks are sorted before the second pass.
    - ``queued``: ``batch`` is a :class:`QueueBatch` (else ``values`` of a chunk, and
      ``(values, first outputs)`` for ``second``).
    """

    first: Callable
    second: Callable
    order_by: str
    queued: bool = False


class QueueBatch(eqx.Module):
    """The points of one queue: ``values`` (each ``(P,)``), ``extra`` (the first pass's
    outputs for the second pass, leading axis ``P``, else ``None``), ``n_valid`` (the
    first ``n_valid`` points are real, the rest padding); static: ``lanes`` (a divisor
    of ``P``) and ``steps`` (steps per segment, at most; default
    :data:`SEGMENT_STEPS`)."""

    values: dict
    extra: dict | None
    n_valid: Array
    lanes: int = eqx.field(static=True)
    steps: int = eqx.field(static=True, default=SEGMENT_STEPS)


#: Primitives of a loop. A computation before or after the queue's solves without one
#: (initial states, reductions) is computed for all the queue's points at once; one with
#: a loop (an indicator's own solve) chunk by chunk, its chunks of padding skipped.
_LOOPS: frozenset[str] = frozenset({"while", "scan"})


def _has_loop(jaxpr) -> bool:
    return any(eqn.primitive.name in _LOOPS for eqn in jaxpr.eqns) or any(
        _has_loop(sub) for sub in subjaxprs(jaxpr)
    )


def _chunk_map(fn, args: tuple, lanes: int, n_valid):
    """``fn(*args)`` vmapped over consecutive chunks of ``lanes`` points of ``args``
    (leading axis ``P``; the vmapped computations are those of a chunk of the chunked
    sweep, so the results are too, bit for bit).

    Without a loop (:data:`_LOOPS`) all the chunks at once: the map as a loop took more
    of XLA's compile than its contents (the paper's section's cold first call, median
    10.26 -> 9.50 s; benchmarks/RESULTS.md, section AG). With one, one chunk at a time,
    and a chunk of padding only (the queue's first ``n_valid`` points are real) is not
    computed: its outputs are zeros."""
    size = jtu.tree_leaves(args)[0].shape[0]
    chunks = jtu.tree_map(lambda a: a.reshape(size // lanes, lanes, *a.shape[1:]), args)
    # Traced once (``fn`` is traced once per program: tests/test_batch.py), here also
    # for the shapes of the padding's zeros.
    solved = eqx.filter_closure_convert(jax.vmap(fn), *jtu.tree_map(lambda a: a[0], chunks))
    if not _has_loop(solved.jaxpr):
        out = jax.vmap(solved)(*chunks)
    else:

        def padding(_):
            return jtu.tree_map(lambda s: jnp.zeros(s.shape, s.dtype), solved.out_struct)

        def chunk_of(item):
            first, chunk = item
            return jax.lax.cond(first < n_valid, lambda c: solved(*c), padding, chunk)

        firsts = jnp.arange(0, size, lanes, dtype=jnp.int32)
        out = jax.lax.map(chunk_of, (firsts, chunks))
    return jtu.tree_map(lambda a: a.reshape(size, *a.shape[2:]), out)


def _solve_queue(starts, args, batch: QueueBatch, numerics, monitor):
    steps = segment_steps_for(numerics.max_steps, batch.steps)
    states, stats = queued_solves(
        starts,
        args,
        batch.n_valid,
        lanes=batch.lanes,
        steps=steps,
        max_steps=numerics.max_steps,
        solver=numerics.solver,
        monitor=monitor,
        rtol=numerics.rtol,
        atol=numerics.atol,
    )
    return states, {"lane_steps": stats.lane_steps, "used_steps": stats.used_steps}


def _fresh(q0, args, numerics, monitor):
    return fresh_segments(
        q0, args, solver=numerics.solver, monitor=monitor, rtol=numerics.rtol, atol=numerics.atol
    )


@eqx.filter_jit
def nominal_queue(batch: QueueBatch, template, protocol, numerics) -> tuple[dict, dict]:
    """``nominal_pass`` of every point of ``batch``, its solves queued on
    ``batch.lanes`` lanes; returns ``(outputs, stats)``, ``stats`` the lane steps
    computed and used (``lane_steps``, ``used_steps``). ``outputs`` also holds
    ``steps_tried``, the steps the solve tried (accepted and rejected), and
    ``twin_cost``, the accepted steps plus three times the rejected ones, by which
    :data:`CLASSIFY_QUEUED` orders the twin pass."""
    monitor = nominal_monitor(numerics)

    def start(v):
        q0, args = nominal_start(with_parameters(template, v), protocol, numerics)
        return _fresh(q0, args, numerics, monitor), args

    starts, args = _chunk_map(start, (batch.values,), batch.lanes, batch.n_valid)
    states, stats = _solve_queue(starts, args, batch, numerics, monitor)

    def finish(v, state):
        system = with_parameters(template, v)
        out = nominal_outputs(system, protocol, numerics, finish_segments(state))
        rejected = state.steps - state.accepted
        return {**out, "steps_tried": state.steps, "twin_cost": state.accepted + 3 * rejected}

    out = _chunk_map(finish, (batch.values, states), batch.lanes, batch.n_valid)
    return out, stats


@eqx.filter_jit
def twin_queue(batch: QueueBatch, template, protocol, numerics) -> tuple[dict, dict]:
    """``twin_pass`` of every point of ``batch`` (``batch.extra``: their
    :func:`nominal_queue` outputs), the twin solves queued; ``(outputs, stats)``."""
    values, nominal = batch.values, batch.extra
    if not uses_twin(numerics):

        def alone(v, nom):
            return twin_outputs(with_parameters(template, v), nom, protocol, numerics, None)

        out = _chunk_map(alone, (values, nominal), batch.lanes, batch.n_valid)
        zero = jnp.zeros((), jnp.int32)
        return out, {"lane_steps": zero, "used_steps": zero}
    monitor = DivergenceMonitor()

    def start(v, nom):
        pair, args = twin_start(with_parameters(template, v), nom, protocol, numerics)
        return _fresh(pair, args, numerics, monitor), args

    starts, args = _chunk_map(start, (values, nominal), batch.lanes, batch.n_valid)
    states, stats = _solve_queue(starts, args, batch, numerics, monitor)

    def finish(v, nom, state):
        system = with_parameters(template, v)
        return twin_outputs(system, nom, protocol, numerics, finish_segments(state))

    out = _chunk_map(finish, (values, nominal, states), batch.lanes, batch.n_valid)
    return out, stats


@eqx.filter_jit
def nominal_batch(values: dict, template, protocol, numerics) -> dict:
    """``nominal_pass`` vmapped over the ``(chunk,)`` parameter ``values``."""

    def one(v):
        return nominal_pass(with_parameters(template, v), protocol, numerics)

    return jax.vmap(one)(values)


@eqx.filter_jit
def twin_batch(inputs: tuple[dict, dict], template, protocol, numerics) -> dict:
    """``twin_pass`` vmapped over ``inputs = (values, nominal)``, ``nominal`` being the
    outputs of :func:`nominal_batch` for the same points."""

    def one(v, nominal):
        return twin_pass(with_parameters(template, v), nominal, protocol, numerics)

    return jax.vmap(one)(*inputs)


#: ``classify_grid``'s sweep: :func:`nominal_queue`, then :func:`twin_queue` ordered by
#: ``twin_cost``, the most first: the nominal solve's accepted steps plus three times its
#: rejected steps. The rejections are where the solve meets a non-smooth event (a stick
#: or a slip: 42 % of the steps tried at the median point of the paper's section), and
#: the twin's two copies meet theirs apart. On that section the twin solve's steps tried
#: fit 0.63 x accepted + 2.12 x rejected + 525 (the C reference's counts; correlation
#: 0.993 with ``twin_cost``, 0.985 with the steps tried, 0.922 with the accepted steps),
#: so each queue's tail is shorter: the twin pass's lane utilisation 0.977 -> 0.988, its
#: lane-steps 1.1 % fewer (the queue's own counts; benchmarks/RESULTS.md, section AG). A
#: solve that rejects no step is ordered by its accepted steps. Same results as
#: ``classify_point`` vmapped, in any order.
CLASSIFY_QUEUED = TwoPassBatch(nominal_queue, twin_queue, "twin_cost", queued=True)

#: The same sweep in chunks (:func:`nominal_batch`, :func:`twin_batch`): with
#: ``queue=False``, and for a twin solve sampled at given times.
CLASSIFY = TwoPassBatch(nominal_batch, twin_batch, "n_steps")


#: The shortest queue segment that is not warned about: a segment spends the step
#: budget exactly, so its length is the largest divisor of ``max_steps`` up to
#: :data:`SEGMENT_STEPS`, and a budget without a divisor from here up is cut into
#: segments of a few steps, each a round of the queue's loop (a prime ``max_steps =
#: 10007``: segments of 1 step, 0.39 s against 0.16 s for ``10000`` on 4 points; the same
#: results).
MIN_SEGMENT_STEPS: int = 8


def _warn_short_segments(max_steps: int) -> None:
    steps = segment_steps_for(max_steps, SEGMENT_STEPS)
    if steps < min(MIN_SEGMENT_STEPS, max_steps):
        better = -(-max_steps // SEGMENT_STEPS) * SEGMENT_STEPS
        warnings.warn(
            f"max_steps={max_steps} has no divisor from {MIN_SEGMENT_STEPS} to "
            f"{SEGMENT_STEPS}: the queue of solves runs in segments of {steps} step(s), "
            f"slower, with the same results. A multiple of {SEGMENT_STEPS} (e.g. "
            f"max_steps={better}) avoids it.",
            UserWarning,
            stacklevel=4,
        )


def classify_batch(protocol, numerics, *, queue: bool = True) -> TwoPassBatch:
    """``classify_grid``'s sweep: :data:`CLASSIFY_QUEUED` (the default), unless an
    indicator samples the twin solve at given times (such a solve cannot be cut into
    segments), or with ``queue=False``: :data:`CLASSIFY`. A ``max_steps`` that the
    queue must cut into segments shorter than :data:`MIN_SEGMENT_STEPS` is warned of."""
    if not queue or (uses_twin(numerics) and twin_times(protocol, numerics) is not None):
        return CLASSIFY
    _warn_short_segments(numerics.max_steps)
    return CLASSIFY_QUEUED
