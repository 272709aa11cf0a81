"""A queue of solves on a fixed number of lanes, each lane refilled as soon as it is free.

A vmapped adaptive solve steps all its lanes until the slowest one is done, so lanes
whose point finished early wait (lane utilisation 0.75 in the nominal pass of the
paper's section in chunks of 128). :func:`queued_solves` instead runs ``lanes`` solves
side by side in segments of ``steps`` steps (``_segments``); after each segment every
lane whose solve is done stores its final state and takes the next solve of the queue,
all inside one ``lax.while_loop``. A solve cut into segments is bit for bit the solve in
one piece, and a lane's arithmetic does not depend on the others, so the results do not
depend on the number of lanes, the order of the queue or which lane takes which solve.
"""

from __future__ import annotations

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from jaxtyping import Array, ArrayLike, Int

from ._field import Args
from ._segments import DONE, RUNNING, SegmentState, _lanes_where, continue_lanes

__all__ = ["QueueStats", "queued_solves"]


class QueueStats(eqx.Module):
    """Lane bookkeeping of :func:`queued_solves`: ``lane_steps``, the steps computed
    (lanes times the steps of each segment's slowest lane, summed over the segments),
    and ``used_steps``, the steps the solves tried; ``used_steps / lane_steps`` is the
    lane utilisation."""

    lane_steps: Array
    used_steps: Array


class _Packing:
    """Rows of a batched pytree packed into two matrices, one of floats and one of
    ``int32`` (integer and boolean leaves), and back, exactly: the queue moves whole
    solves between lanes and storage with a few gathers and scatters of rows instead
    of one per leaf (half the program, measured)."""

    def __init__(self, batched):
        leaves, self.treedef = jtu.tree_flatten(batched)
        self.shapes = [leaf.shape[1:] for leaf in leaves]
        self.dtypes = [leaf.dtype for leaf in leaves]
        self.floats = [jnp.issubdtype(d, jnp.floating) for d in self.dtypes]
        float_dtypes = [d for d, f in zip(self.dtypes, self.floats, strict=True) if f]
        self.float_dtype = jnp.result_type(*float_dtypes) if float_dtypes else jnp.float32

    def pack(self, batched) -> tuple[Array, Array]:
        leaves = jtu.tree_leaves(batched)
        rows = leaves[0].shape[0]
        floats = [
            leaf.reshape(rows, -1).astype(self.float_dtype)
            for leaf, f in zip(leaves, self.floats, strict=True)
            if f
        ]
        ints = [
            leaf.reshape(rows, -1).astype(jnp.int32)
            for leaf, f in zip(leaves, self.floats, strict=True)
            if not f
        ]
        empty = jnp.zeros((rows, 0))
        return (
            jnp.concatenate(floats, axis=1) if floats else empty.astype(self.float_dtype),
            jnp.concatenate(ints, axis=1) if ints else empty.astype(jnp.int32),
        )

    def unpack(self, floats: Array, ints: Array):
        rows = floats.shape[0]
        leaves, at = [], {True: 0, False: 0}
        for shape, dtype, f in zip(self.shapes, self.dtypes, self.floats, strict=True):
            size = math.prod(shape)
            source = floats if f else ints
            part = source[:, at[f] : at[f] + size]
            at[f] += size
            leaves.append(part.reshape(rows, *shape).astype(dtype))
        return jtu.tree_unflatten(self.treedef, leaves)


#: The fewest lanes a queue runs on (a queue of fewer solves is padded).
MIN_LANES: int = 2


def _repeat_last(a: Array, rows: int) -> Array:
    return jnp.concatenate([a, jnp.repeat(a[-1:], rows, axis=0)])


def queued_solves(
    starts: SegmentState,
    args: Args,
    n_valid: Int[ArrayLike, ""],
    *,
    lanes: int,
    steps: int,
    max_steps: int,
    solver,
    monitor,
    rtol: ArrayLike,
    atol: ArrayLike,
) -> tuple[SegmentState, QueueStats]:
    """The final :class:`SegmentState` of every solve of a queue.

    - ``starts``: the solves before their first step
      (:func:`~stickslip_jax.numerics.fresh_segments`), leading axis ``P``;
      ``args``: their solver arguments, leading axis ``P``.
    - ``n_valid``: only the first ``n_valid`` solves are run (the rest is padding, so a
      queue of any length up to ``P`` reuses one compiled function); the states of the
      others are returned as they came.
    - ``lanes``: solves side by side (vmapped; at least :data:`MIN_LANES`, so that a
      solve's result does not depend on its lanes); ``steps``: steps per segment, a divisor
      of ``max_steps``; ``solver``, ``monitor``, ``rtol``, ``atol`` as in
      :func:`~stickslip_jax.numerics.solve_copies`.
    """
    size = jtu.tree_leaves(starts)[0].shape[0]
    n_valid = jnp.minimum(jnp.asarray(n_valid, jnp.int32), size)
    solve = {
        "steps": steps,
        "max_steps": max_steps,
        "solver": solver,
        "monitor": monitor,
        "rtol": rtol,
        "atol": atol,
    }
    if size < MIN_LANES:
        # One lane compiles to other arithmetic (fig. 11a's nominal solve: 6293 steps
        # against 6304 on 2 or more lanes and in chunks of any size): a padded second.
        grow = functools.partial(_repeat_last, rows=MIN_LANES - size)
        padded = (jtu.tree_map(grow, starts), jtu.tree_map(grow, args))
        out, stats = queued_solves(*padded, n_valid, lanes=MIN_LANES, **solve)
        return jtu.tree_map(lambda a: a[:size], out), stats
    lanes = max(min(lanes, size), MIN_LANES)
    counter = jnp.int64 if jax.config.jax_enable_x64 else jnp.int32
    states = _Packing(starts)
    arguments = _Packing(args)
    start_f, start_i = states.pack(starts)
    args_f, args_i = arguments.pack(args)

    # The lanes are carried as pytrees (the step loop's operands). A lane is free when
    # its point is -1; each turn of the loop first gives the free lanes the next solves
    # of the queue, in lane order (so the first turn fills them all), then runs a
    # segment, then stores the finished solves. Rows are packed only to be stored, and
    # a refill's rows are unpacked into the select that takes them, where XLA fuses the
    # slices (unpacking every lane every segment made a slice kernel per leaf).
    def placeholder(a):
        return jnp.broadcast_to(a[:1], (lanes, *a.shape[1:]))

    free_lanes = jtu.tree_map(placeholder, starts)
    free_lanes = eqx.tree_at(lambda s: s.code, free_lanes, jnp.full((lanes,), DONE, jnp.int8))
    carry = (
        free_lanes,
        jtu.tree_map(placeholder, args),
        jnp.full((lanes,), -1, jnp.int32),
        jnp.zeros((), jnp.int32),
        # The finished solves, and a spare last row that takes the other lanes' writes
        # (no index out of range, so no scatter relies on dropping one).
        tuple(_repeat_last(a, 1) for a in (start_f, start_i)),
        jnp.zeros((), counter),
        jnp.zeros((), counter),
    )

    def cond(carry):
        _, _, point, following, *_ = carry
        return jnp.any(point >= 0) | (following < n_valid)

    def body(carry):
        lane, lane_args, point, following, out, lane_steps, used = carry
        # The next solves of the queue for the free lanes, in lane order.
        free = point < 0
        candidate = following + jnp.cumsum(free, dtype=jnp.int32) - 1
        refill = free & (candidate < n_valid)
        new = jnp.minimum(candidate, size - 1)
        lane = _lanes_where(refill, states.unpack(start_f[new], start_i[new]), lane)
        lane_args = _lanes_where(refill, arguments.unpack(args_f[new], args_i[new]), lane_args)
        point = jnp.where(refill, candidate, point)
        following = following + jnp.sum(refill, dtype=jnp.int32)
        after = continue_lanes(lane, lane_args, **solve)
        taken = after.steps - lane.steps
        lane_steps = lane_steps + lanes * jnp.max(taken).astype(counter)
        used = used + jnp.sum(taken, dtype=counter)
        # Store the finished solves; the other lanes write the spare row.
        done = (after.code != RUNNING) & (point >= 0)
        rows = jnp.where(done, point, size)
        out = tuple(
            o.at[rows].set(x, mode="promise_in_bounds")
            for o, x in zip(out, states.pack(after), strict=True)
        )
        point = jnp.where(done, -1, point)
        return after, lane_args, point, following, out, lane_steps, used

    *_, out, lane_steps, used = jax.lax.while_loop(cond, body, carry)
    out = tuple(o[:size] for o in out)
    return states.unpack(*out), QueueStats(lane_steps=lane_steps, used_steps=used)
