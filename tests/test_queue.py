"""Solves in segments and the queue of solves: bit for bit the solve in one piece.

The reference is the library's solve in one piece (``solve_copies``, whose agreement
with the exact event-driven solution the other tests check): cutting a solve into
segments, moving it between lanes or reordering the queue must not change a bit.

The queue is ``classify_grid``'s default (``Execution(queue=True)``), so the default
run's tests of ``classify_grid`` (against the exact event-driven solution, across
batches, orders and devices) are tests of the queue; here the parts, and the sweep
against chunks (``queue=False``). All ``slow`` except the sweep against chunks on the
paper's system.
"""

import threading
import warnings

import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
import pytest
from jax._src import monitoring

import stickslip_jax as ss
from stickslip_jax import models
from stickslip_jax.indicators import make_args, nominal_monitor, resolve_indicators
from stickslip_jax.monitors import DivergenceMonitor
from stickslip_jax.numerics import (
    Numerics,
    Protocol,
    continue_lanes,
    continue_segments,
    finish_segments,
    fresh_segments,
    queued_solves,
    resolve_numerics,
    resolve_protocol,
    segment_steps_for,
    solve_copies,
)
from stickslip_jax.numerics._segments import RUNNING
from stickslip_jax.sweep import CLASSIFY, CLASSIFY_QUEUED, QueueBatch, classify_batch, nominal_queue
from stickslip_jax.sweep._passes import _chunk_map

#: Points of the paper's section (T02 = 19.62): stick-slip, chaotic, slip-slip, and
#: T01 = 0 (no friction on the first mass).
POINTS = {"v0": [1.0, 1.4, 2.5, 0.4, 3.3, 1.8], "T01": [30.0, 29.43, 30.0, 10.0, 0.0, 45.0]}


def _setup(t_end=40.0, t_transient=20.0, max_steps=200_000):
    dt = np.dtype("float64")
    system = models.TwoMassBelt(T02=19.62)
    protocol = resolve_protocol(Protocol(t_end=t_end, t_transient=t_transient), system, dt)
    indicators = resolve_indicators(("twin",), t_transient=t_transient, t_end=t_end, dtype=dt)
    numerics = resolve_numerics(Numerics(max_steps=max_steps), indicators)
    return system, protocol, numerics


def _args(system, protocol, numerics, v0, t01):
    point = models.with_parameters(system, {"v0": jnp.asarray(v0), "T01": jnp.asarray(t01)})
    return make_args(point, protocol, numerics)


def _batched_args(system, protocol, numerics, points):
    return jax.vmap(lambda v, t: _args(system, protocol, numerics, v, t))(
        jnp.asarray(points["v0"]), jnp.asarray(points["T01"])
    )


def _assert_same(a, b):
    la, lb = jtu.tree_leaves(a), jtu.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def _one_piece(q0, args, numerics, monitor):
    return jax.vmap(
        lambda q, a: solve_copies(
            q,
            a,
            solver=numerics.solver,
            monitor=monitor,
            rtol=numerics.rtol,
            atol=numerics.atol,
            max_steps=numerics.max_steps,
        )
    )(q0, args)


def _without_budget(kw):
    return {k: v for k, v in kw.items() if k != "max_steps"}


def _in_segments(q0, args, numerics, monitor, steps, form="vmap"):
    """The solves cut into segments of ``steps`` steps: ``continue_segments`` vmapped
    (``form="vmap"``) or ``continue_lanes``, the batched form the queue uses."""
    kw = {"solver": numerics.solver, "monitor": monitor, "rtol": numerics.rtol}
    kw["atol"] = numerics.atol
    kw["max_steps"] = numerics.max_steps
    start = jax.jit(jax.vmap(lambda q, a: fresh_segments(q, a, **_without_budget(kw))))
    if form == "vmap":
        segment = jax.jit(jax.vmap(lambda s, a: continue_segments(s, a, steps=steps, **kw)))
    else:
        segment = jax.jit(lambda s, a: continue_lanes(s, a, steps=steps, **kw))
    state = start(q0, args)
    segments = 0
    while bool(jnp.any(state.code == RUNNING)):
        state = segment(state, args)
        segments += 1
    return jax.vmap(finish_segments)(state), segments


@pytest.mark.slow
@pytest.mark.parametrize("form", ["vmap", "lanes"])
@pytest.mark.parametrize("steps", [7, 64, 1000])
def test_segments_equal_the_solve_in_one_piece(steps, form):
    # The nominal solve (one copy, the window monitor) and the twin solve (two copies,
    # the divergence monitor) in segments of 7, 64 and 1000 steps, against the solve in
    # one piece: state, accumulators, status and step counts identical bit for bit;
    # per solve, vmapped, and in the batched form the queue uses.
    system, protocol, numerics = _setup(max_steps=7 * 1000 * 64)
    args = _batched_args(system, protocol, numerics, POINTS)
    n = len(POINTS["v0"])
    single = jnp.broadcast_to(protocol.y0[None], (n, 1, 4))
    pair = jnp.broadcast_to(protocol.y0[None], (n, 2, 4)).at[:, 1, 0].add(1e-3)
    for q0, monitor in ((single, nominal_monitor(numerics)), (pair, DivergenceMonitor())):
        whole = _one_piece(q0, args, numerics, monitor)
        cut, segments = _in_segments(q0, args, numerics, monitor, steps, form)
        assert segments >= int(np.max(whole.num_accepted_steps)) // steps
        _assert_same(whole.y, cut.y)
        _assert_same(whole.acc, cut.acc)
        _assert_same(whole.status, cut.status)
        _assert_same(whole.num_accepted_steps, cut.num_accepted_steps)
        assert (np.asarray(cut.status) == 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("form", ["vmap", "lanes"])
def test_segments_spend_the_step_budget_as_one_piece(form):
    # A budget of 300 steps runs out before t_end: the segmented solve stops at the same
    # step with the same state and status (max_steps_reached).
    system, protocol, numerics = _setup(max_steps=300)
    args = _batched_args(system, protocol, numerics, POINTS)
    q0 = jnp.broadcast_to(protocol.y0[None], (len(POINTS["v0"]), 1, 4))
    monitor = nominal_monitor(numerics)
    whole = _one_piece(q0, args, numerics, monitor)
    cut, _ = _in_segments(q0, args, numerics, monitor, segment_steps_for(300, 64), form)
    assert (np.asarray(whole.status) == 1).all()
    _assert_same(whole.status, cut.status)
    _assert_same(whole.y, cut.y)
    _assert_same(whole.num_accepted_steps, cut.num_accepted_steps)


@pytest.mark.slow
def test_segment_steps_divide_the_budget():
    assert segment_steps_for(200_000, 64) == 64
    assert segment_steps_for(200_000, 63) == 50
    assert segment_steps_for(300, 64) == 60
    assert segment_steps_for(7, 64) == 7
    assert segment_steps_for(13, 12) == 1
    with pytest.raises(ValueError, match="divide"):
        system, protocol, numerics = _setup(max_steps=300)
        args = _args(system, protocol, numerics, 1.0, 30.0)
        monitor = nominal_monitor(numerics)
        kw = {"solver": numerics.solver, "monitor": monitor}
        kw |= {"rtol": numerics.rtol, "atol": numerics.atol}
        state = fresh_segments(protocol.y0[None], args, **kw)
        continue_segments(state, args, steps=7, max_steps=300, **kw)
    with pytest.raises(ValueError, match="divide"):
        batch = jtu.tree_map(lambda a: jnp.asarray(a)[None], (state, args))
        continue_lanes(*batch, steps=7, max_steps=300, **kw)


def _queue(points, order, lanes, padding, numerics, protocol, system):
    """The queued nominal solves of ``points`` in ``order``, with ``padding`` extra
    copies of the last point after ``n_valid``; returns their finished states in the
    original order and the lane statistics."""
    monitor = nominal_monitor(numerics)
    kw = {"solver": numerics.solver, "monitor": monitor, "rtol": numerics.rtol}
    kw["atol"] = numerics.atol
    ordered = {k: [v[i] for i in order] + [v[order[-1]]] * padding for k, v in points.items()}
    args = _batched_args(system, protocol, numerics, ordered)
    starts = jax.vmap(lambda a: fresh_segments(protocol.y0[None], a, **kw))(args)
    run = jax.jit(
        lambda s, a: queued_solves(
            s, a, len(order), lanes=lanes, steps=64, max_steps=numerics.max_steps, **kw
        )
    )
    states, stats = run(starts, args)
    out = jax.vmap(finish_segments)(states)
    back = np.argsort(order)
    return jtu.tree_map(lambda x: np.asarray(x)[: len(order)][back], out), states, stats


@pytest.mark.slow
def test_queue_equals_one_piece_whatever_lanes_and_order():
    # Twelve points on 3 and on 5 lanes, in grid order and reversed, with padding that
    # must never be solved: identical to the solves in one piece.
    system, protocol, numerics = _setup()
    points = {
        "v0": list(np.repeat(POINTS["v0"], 2)),
        "T01": list(np.tile([29.43, 30.0], 6) + np.repeat(np.arange(6.0), 2)),
    }
    n = len(points["v0"])
    args = _batched_args(system, protocol, numerics, points)
    q0 = jnp.broadcast_to(protocol.y0[None], (n, 1, 4))
    whole = jtu.tree_map(np.asarray, _one_piece(q0, args, numerics, nominal_monitor(numerics)))
    for lanes, order in ((3, list(range(n))), (5, list(range(n))[::-1])):
        got, states, stats = _queue(points, order, lanes, 4, numerics, protocol, system)
        _assert_same(whole.y, got.y)
        _assert_same(whole.acc, got.acc)
        _assert_same(whole.num_accepted_steps, got.num_accepted_steps)
        # The padding was never solved; every valid solve is counted once.
        assert (np.asarray(states.steps)[n:] == 0).all()
        assert int(stats.used_steps) == int(np.asarray(states.steps)[:n].sum())
        assert int(stats.lane_steps) >= int(stats.used_steps)


@pytest.mark.slow
@pytest.mark.parametrize("v0", [1.4, [1.4, 2.0]], ids=["one_point", "one_lane"])
def test_queue_of_one_solve_or_on_one_lane_equals_chunks(v0):
    # A queue of one solve, or on one lane, compiles to other arithmetic unless padded
    # to two lanes (measured at the paper's point of fig. 11a: 6293 nominal steps
    # against 6304): the same results as chunks.
    kw = {"v0": v0, "T01": 29.43, "T02": 40.0, "chunk_size": 1}
    queued = ss.classify_grid(**kw)
    chunked = ss.classify_grid(**kw, queue=False)
    for name in queued.data_vars:
        np.testing.assert_array_equal(queued[name].values, chunked[name].values, err_msg=name)


@pytest.mark.slow
def test_queue_keeps_lanes_busier_than_chunks():
    # Lane utilisation (steps used / steps computed) of the queue against chunks of the
    # same points in the same order: a chunk computes max(steps) per lane.
    system, protocol, numerics = _setup()
    rng = np.random.default_rng(3)
    points = {"v0": list(rng.uniform(0.3, 3.9, 24)), "T01": list(rng.uniform(0, 50, 24))}
    lanes = 4
    _, states, stats = _queue(points, list(range(24)), lanes, 0, numerics, protocol, system)
    steps = np.asarray(states.steps)
    chunks = steps.sum() / (lanes * steps.reshape(-1, lanes).max(axis=1).sum())
    queue = int(stats.used_steps) / int(stats.lane_steps)
    assert queue > chunks
    assert queue > 0.85


def test_nominal_queue_reports_the_steps_each_solve_tried():
    # The queued sweep orders its twin pass by each nominal solve's accepted steps plus
    # three times its rejected ones (the steps tried less the accepted: they predict
    # the twin's cost better, benchmarks/RESULTS.md, sections AF and AG). Per point the
    # steps tried add up to the steps the queue's own bookkeeping counted, and exceed
    # the accepted steps where a step was rejected; the two padding points count none.
    system, protocol, numerics = _setup()
    values = {k: jnp.asarray(v + v[-1:] * 2) for k, v in POINTS.items()}
    batch = QueueBatch(values, None, jnp.asarray(len(POINTS["v0"])), lanes=2)
    out, stats = nominal_queue(batch, system, protocol, numerics)
    tried, accepted = np.asarray(out["steps_tried"]), np.asarray(out["n_steps"])
    assert CLASSIFY_QUEUED.order_by == "twin_cost"
    np.testing.assert_array_equal(out["twin_cost"], accepted + 3 * (tried - accepted))
    assert tried.sum() == int(stats["used_steps"])
    assert (tried[6:] == 0).all()
    assert (tried[:6] >= accepted[:6]).all() and (tried[:6] > accepted[:6]).any()


def test_parts_around_the_queue_mapped_at_once_unless_they_loop():
    # The parts before and after the queue's solves (``_chunk_map``): without a loop
    # all the queue's points at once, padding too; with a loop (an indicator's own
    # solve) chunk by chunk, the chunks of padding only skipped (zeros). Eight points
    # on two lanes, three real: chunks 0 and 1 are computed, 2 and 3 are padding.
    x = jnp.arange(1.0, 9.0)
    doubled = _chunk_map(lambda a: 2.0 * a, (x,), 2, jnp.asarray(3))
    np.testing.assert_array_equal(doubled, 2.0 * np.arange(1.0, 9.0))

    def four_times(a):
        return jax.lax.while_loop(lambda s: s[0] < 3, lambda s: (s[0] + 1, s[1] + a), (0, a))[1]

    looped = _chunk_map(four_times, (x,), 2, jnp.asarray(3))
    np.testing.assert_array_equal(looped, [4.0, 8.0, 12.0, 16.0, 0.0, 0.0, 0.0, 0.0])
    nested = _chunk_map(lambda a: jax.jit(four_times)(a), (x,), 2, jnp.asarray(1))
    np.testing.assert_array_equal(nested, [4.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


@pytest.mark.parametrize(
    "indicators",
    [
        pytest.param(("twin",), id="twin"),
        pytest.param(("twin", "maxima"), id="maxima", marks=pytest.mark.slow),
        pytest.param(
            ("twin", ss.LyapunovExponent(time=30.0)), id="twin+lyapunov", marks=pytest.mark.slow
        ),
        pytest.param(("lyapunov",), id="lyapunov", marks=pytest.mark.slow),
    ],
)
def test_queued_sweep_equals_chunked_sweep(indicators):
    # classify_grid through the queue (the default) and through chunks: every variable
    # identical bit for bit, also with a monitoring indicator, an indicator with a solve
    # of its own, and none that uses the twin solve.
    kw = {
        "v0": np.array([0.4, 1.0, 1.4, 2.5, 3.3]),
        "T01": np.array([0.0, 29.43, 45.0]),
        "T02": 19.62,
        "t_end": 40.0,
        "t_transient": 20.0,
        "indicators": indicators,
        "chunk_size": 4,
    }
    assert classify_batch(*_setup()[1:]) is CLASSIFY_QUEUED
    assert classify_batch(*_setup()[1:], queue=False) is CLASSIFY
    queued = ss.classify_grid(**kw)
    chunked = ss.classify_grid(**kw, queue=False)
    assert set(queued.data_vars) == set(chunked.data_vars)
    for name in queued.data_vars:
        np.testing.assert_array_equal(queued[name].values, chunked[name].values, err_msg=name)
    assert (queued.status.values == 0).all()


@pytest.mark.parametrize(
    "system, grid",
    [
        (models.SingleMassBelt(), {"v0": np.array([0.3, 0.8, 1.5]), "k": np.array([1.0, 3.0])}),
        (models.SpringBlockChain(3), {"v0": np.linspace(0.2, 1.5, 5)}),
    ],
    ids=["single_mass", "chain3"],
)
@pytest.mark.slow
def test_queued_sweep_equals_chunked_sweep_on_other_systems(system, grid):
    # One mass and a chain of three blocks: the queue gives the chunks' Dataset.
    kw = {"t_end": 30.0, "t_transient": 15.0, "chunk_size": 2, **grid}
    queued = ss.classify_grid(system, **kw)
    chunked = ss.classify_grid(system, **kw, queue=False)
    for name in queued.data_vars:
        np.testing.assert_array_equal(queued[name].values, chunked[name].values, err_msg=name)
    assert (queued.status.values == 0).all()


@pytest.mark.slow
def test_sampled_twin_solve_uses_chunks():
    # The orbit test samples the twin solve at given times: such a solve is not cut.
    t_end, t_transient = 40.0, 20.0
    dt = np.dtype("float64")
    system = models.TwoMassBelt()
    protocol = resolve_protocol(Protocol(t_end=t_end, t_transient=t_transient), system, dt)
    indicators = resolve_indicators(
        ("twin", "orbit"),
        t_transient=t_transient,
        t_end=t_end,
        dtype=dt,
    )
    numerics = resolve_numerics(Numerics(), indicators)
    assert classify_batch(protocol, numerics, queue=True) is CLASSIFY


def test_second_pass_compiles_while_the_first_runs():
    # The twin pass's program is compiled in a background thread while the nominal
    # pass compiles and runs, and the twin call finds it compiled: each of the two
    # programs is compiled (or loaded from the persistent cache) once, the second
    # in that thread. Results: the other tests (this is how every queued sweep runs).
    compiled = []

    def listen(event, duration, **kw):
        if event == "/jax/core/compile/backend_compile_duration":
            compiled.append((threading.current_thread().name, kw.get("fun_name")))

    jax.clear_caches()  # compile here, whatever ran before in this process
    monitoring.register_event_duration_secs_listener(listen)
    try:
        ss.classify_grid(v0=np.array([1.0, 2.5]), T01=np.array([30.0, 0.5]), T02=19.62)
    finally:
        monitoring.unregister_event_duration_listener(listen)
    programs = [thread for thread, name in compiled if name == "jit(_program)"]
    assert programs == ["MainThread", "stickslip_jax-compile"]


@pytest.mark.parametrize("max_steps", [2**31, 2**32 + 100])
def test_a_step_budget_past_the_32_bit_step_counts_is_refused(max_steps):
    # The queue counts a solve's steps in int32 and compared them with the budget
    # wrapped around: 2**31 failed every point (max_steps_reached after its first
    # segment), 2**32 + 100 allowed 100 steps, while the chunks (queue=False) solved
    # them. Now refused before anything is traced.
    with pytest.raises(ValueError, match="max_steps"):
        Numerics(max_steps=max_steps)
    with pytest.raises(ValueError, match="max_steps"):
        ss.classify_grid(v0=2.5, T01=30.0, T02=19.62, max_steps=max_steps)
    with pytest.raises(ValueError, match="max_steps"):
        continue_segments(None, None, steps=64, max_steps=max_steps, solver=None,
                          monitor=None, rtol=1e-8, atol=1e-8)  # fmt: skip
    assert Numerics(max_steps=2**31 - 1).max_steps == 2**31 - 1


def test_a_step_budget_cut_into_short_segments_is_warned_of():
    # A segment spends the step budget exactly: a prime max_steps gives segments of one
    # step (2.4x slower on 4 points, measured). classify_grid's sweep (classify_batch,
    # before anything is traced) warns, naming a budget that avoids it; a budget with
    # a divisor of 8 .. 64, one that fits in one segment, or the chunks, do not.
    def batch(max_steps, queue=True):
        return classify_batch(
            None, resolve_numerics(Numerics(max_steps=max_steps), ()), queue=queue
        )

    with pytest.warns(UserWarning, match=r"max_steps=10007 .* segments of 1 step.*10048"):
        assert batch(10007) is CLASSIFY_QUEUED
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for max_steps in (10000, 12345 * 8, 7):
            assert batch(max_steps) is CLASSIFY_QUEUED
        assert batch(10007, queue=False) is CLASSIFY
