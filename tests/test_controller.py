"""The solves' step-size controller and the trace cache of the projected step.

``EscapeStop`` replaced a diffrax ``Event`` on the escape condition: the reference here
is diffrax's own event machinery on the same solve (``ClipStepSizeController`` with
``Event``, the library's solve before the change), which must stop at the same step
with the same state. ``traced_once`` must run the function's Python once per
signature and give what the function gives.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from stickslip_jax import models
from stickslip_jax.numerics import Args, NullMonitor, ProjectedSolver, status_of, vector_field
from stickslip_jax.numerics._controller import EscapeStop, window_controller
from stickslip_jax.numerics._solver import _q_norm
from stickslip_jax.numerics._tracing import traced_once

RTOL, ATOL = 1e-8, 1e-8


def _args(radius: float) -> Args:
    system = models.TwoMassBelt(v0=1.0, T01=30.0, T02=19.62)
    return Args(
        system, jnp.asarray(1e-5), jnp.asarray(20.0), jnp.asarray(40.0), jnp.asarray(radius)
    )


def _solve(q0, args: Args, *, with_event: bool):
    y0 = {"q": q0, "stuck": jnp.zeros((q0.shape[0], q0.shape[1] // 2))}
    if with_event:
        controller = diffrax.ClipStepSizeController(
            diffrax.PIDController(rtol=RTOL, atol=ATOL, norm=_q_norm),
            step_ts=jnp.reshape(args.t_window, (1,)),
        )
        # The library's condition before the change, written out here.
        event = diffrax.Event(
            lambda t, y, a, **kw: (
                jnp.any(~jnp.isfinite(y["q"])) | jnp.any(jnp.abs(y["q"]) > a.escape_radius)
            )
        )
    else:
        controller, event = window_controller(args, RTOL, ATOL, _q_norm, q0.dtype), None
    return diffrax.diffeqsolve(
        diffrax.ODETerm(vector_field),
        ProjectedSolver(diffrax.Tsit5(), NullMonitor()),
        t0=jnp.asarray(0.0),
        t1=args.t_end,
        dt0=None,
        y0=y0,
        args=args,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=controller,
        max_steps=100_000,
        throw=False,
        event=event,
    )


@pytest.mark.parametrize("radius", [0.6, 1e6])
def test_escape_stop_equals_the_event(radius):
    """Same steps, same stop, same final state as diffrax's Event (radius 0.6: the
    masses leave it mid-solve; 1e6: never)."""
    q0 = jnp.asarray([[0.01, 0.5, 0.01, 0.5]])
    args = _args(radius)
    new, ref = _solve(q0, args, with_event=False), _solve(q0, args, with_event=True)
    assert new.result == ref.result
    expected = diffrax.RESULTS.event_occurred if radius < 1 else diffrax.RESULTS.successful
    assert ref.result == expected
    for key in ("num_steps", "num_accepted_steps"):
        assert int(new.stats[key]) == int(ref.stats[key])
    np.testing.assert_array_equal(np.asarray(new.ts), np.asarray(ref.ts))
    np.testing.assert_array_equal(np.asarray(new.ys["q"]), np.asarray(ref.ys["q"]))
    if radius < 1:
        assert float(new.ts[-1]) < float(args.t_end)
        assert float(jnp.max(jnp.abs(new.ys["q"]))) > radius
        assert int(status_of(new.result, new.ys["q"][-1])) == 3  # escaped


def test_escape_stop_stops_an_escaped_start_after_one_step():
    q0 = jnp.asarray([[2.0, 0.5, 0.01, 0.5]])
    sol = _solve(q0, _args(1.0), with_event=False)
    assert sol.result == diffrax.RESULTS.event_occurred
    assert int(sol.stats["num_accepted_steps"]) == 1
    assert int(status_of(sol.result, sol.ys["q"][-1])) == 3


def test_escape_stop_has_its_controllers_tolerances_and_norm():
    pid = diffrax.PIDController(rtol=RTOL, atol=ATOL)
    stop = EscapeStop(pid)
    assert (stop.rtol, stop.atol, stop.norm) == (pid.rtol, pid.atol, pid.norm)


def test_traced_once_traces_once_per_signature():
    calls = []

    def f(x, scale, y):
        calls.append(1)
        return {"sum": x * scale + y["a"], "n": y["n"]}

    cached = traced_once(f)

    @jax.jit
    def twice(x, y):
        first = cached(x, 2.0, {"a": y, "n": 3})
        return cached(first["sum"], 2.0, {"a": y, "n": 3})["sum"]

    x, y = jnp.arange(3.0), jnp.ones(3)
    np.testing.assert_array_equal(twice(x, y), (x * 2.0 + y) * 2.0 + y)
    assert len(calls) == 1
    # Another static value or shape: traced again.
    jax.jit(lambda x, y: cached(x, 3.0, {"a": y, "n": 3}))(x, y)
    assert len(calls) == 2
    jax.jit(lambda x, y: cached(x, 3.0, {"a": y, "n": 3}))(x[:2], y[:2])
    assert len(calls) == 3


def test_traced_once_passes_unhashable_arguments_through():
    calls = []

    def f(x, table):
        calls.append(1)
        return x + table.sum()  # a NumPy array, used at trace time

    cached = traced_once(f)
    table = np.arange(4.0)
    out = jax.jit(lambda x: cached(x, table) + cached(x, table))(jnp.asarray(1.0))
    assert float(out) == 2 * (1.0 + 6.0)
    assert len(calls) == 2


def test_traced_once_passes_arrays_read_in_python_through():
    """A concrete array that ``fn`` reads in Python (a user's module might hold a count
    as an array): called as it was, not traced."""

    def f(x, repeats):
        for _ in range(int(repeats)):  # needs the value
            x = x + 1.0
        return x

    cached = traced_once(f)
    repeats = jnp.asarray(3)
    assert float(jax.jit(lambda x: cached(x, repeats))(jnp.asarray(2.0))) == 5.0
