"""The straight-line Runge-Kutta step against diffrax's own step (same method), and the
projected step's handling of trial steps to states that are not finite."""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, testing as reference
from stickslip_jax.models import AbstractForce, ParameterInfo
from stickslip_jax.numerics import AbstractWrappingSolver
from stickslip_jax.numerics._rk import _straight_line_step, rk_step, straight_line_capable

SOLVERS = [
    diffrax.Tsit5(),
    diffrax.Dopri5(),
    diffrax.Dopri8(),
    diffrax.Bosh3(),
    diffrax.Heun(),
    diffrax.Ralston(),
]


def _vf(t, y, args):
    """A smooth non-autonomous system on a dict state (like the library's)."""
    q, s = y["q"], y["s"]
    dq = jnp.stack([q[1], -jnp.sin(q[0]) - 0.3 * q[1] + jnp.cos(t) * s[0]])
    return {"q": dq, "s": jnp.asarray([args]) * s}


TERMS = diffrax.ODETerm(_vf)
Y0 = {"q": jnp.asarray([0.7, -0.2]), "s": jnp.asarray([0.4])}
ARGS = jnp.asarray(-0.5)


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree_util.tree_leaves(tree)]


def _assert_close(a, b, rtol=1e-13):
    for x, y in zip(_leaves(a), _leaves(b), strict=True):
        np.testing.assert_allclose(x, y, rtol=rtol, atol=1e-15)


@pytest.mark.parametrize("solver", SOLVERS, ids=lambda s: type(s).__name__)
def test_straight_line_step_equals_diffrax_step(solver):
    """Fifty steps of each, chained: states, errors, dense output and FSAL caches."""
    assert straight_line_capable(solver, TERMS, 0.0, 0.1, Y0, ARGS)
    t0, y_ref, y_new = jnp.asarray(0.0), Y0, Y0
    s_ref = solver.init(TERMS, t0, t0 + 0.1, Y0, ARGS)
    s_new = s_ref
    ref_step = eqx.filter_jit(solver.step)
    new_step = eqx.filter_jit(_straight_line_step)
    for i in range(50):
        t1 = t0 + 0.05 + 0.01 * (i % 3)
        jump = jnp.asarray(i == 20)
        ref = ref_step(TERMS, t0, t1, y_ref, ARGS, s_ref, jump)
        new = new_step(solver, TERMS, t0, t1, y_new, ARGS, s_new, jump)
        _assert_close(new[0], ref[0])  # y1
        _assert_close(new[1], ref[1], rtol=1e-9)  # error estimate (differences of k)
        _assert_close(new[2]["k"], ref[2]["k"])
        if ref[3] is not None:
            assert not bool(ref[3][0]) and not bool(new[3][0])
            _assert_close(new[3][1], ref[3][1])
        else:
            assert new[3] is None
        y_ref, s_ref, y_new, s_new, t0 = ref[0], ref[3], new[0], new[3], t1


def test_first_stage_reevaluated_only_in_lanes_that_need_it():
    """A lane's step never depends on whether another lane's FSAL cache is invalid."""
    solver = diffrax.Tsit5()
    t0, t1 = jnp.asarray(0.0), jnp.asarray(0.1)
    f_true = _vf(t0, Y0, ARGS)
    # A deliberately stale cache, distinguishable from f(t0, y0).
    f_stale = jax.tree_util.tree_map(lambda x: x + 0.25, f_true)
    first = jnp.asarray([False, True])
    cache = jax.tree_util.tree_map(lambda a, b: jnp.stack([a, b]), f_stale, f_stale)
    ys = jax.tree_util.tree_map(lambda a: jnp.stack([a, a]), Y0)

    def one(y, first_step, f):
        return _straight_line_step(solver, TERMS, t0, t1, y, ARGS, (first_step, f), False)[0]

    batched = jax.jit(jax.vmap(one))
    mixed = batched(ys, first, cache)
    # The same compiled step with both lanes alike: no lane / every lane re-evaluates.
    stale = batched(ys, jnp.asarray([False, False]), cache)
    fresh = batched(ys, jnp.asarray([True, True]), cache)
    for leaf_m, leaf_s, leaf_f in zip(_leaves(mixed), _leaves(stale), _leaves(fresh), strict=True):
        np.testing.assert_array_equal(leaf_m[0], leaf_s[0])  # kept its cache
        np.testing.assert_array_equal(leaf_m[1], leaf_f[1])  # re-evaluated
        assert not np.array_equal(leaf_s[0], leaf_f[0])


def test_rk_step_falls_back_to_the_solver_step():
    class Custom(diffrax.Tsit5):
        def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
            out = super().step(terms, t0, t1, y0, args, solver_state, made_jump)
            return (jax.tree_util.tree_map(lambda x: x + 1.0, out[0]), *out[1:])

    solver = Custom()
    assert not straight_line_capable(solver, TERMS, 0.0, 0.1, Y0, ARGS)
    assert not straight_line_capable(diffrax.Kvaerno5(), TERMS, 0.0, 0.1, Y0, ARGS)
    state = solver.init(TERMS, 0.0, 0.1, Y0, ARGS)
    out = rk_step(solver, TERMS, 0.0, 0.1, Y0, ARGS, state, False)
    ref = diffrax.Tsit5().step(TERMS, 0.0, 0.1, Y0, ARGS, state, False)
    _assert_close(out[0], jax.tree_util.tree_map(lambda x: x + 1.0, ref[0]))


def test_projected_step_equals_full_state_step():
    """ProjectedSolver's step on q with frozen stick flags = diffrax's on the whole state."""
    from stickslip_jax import models
    from stickslip_jax.numerics import Args, NullMonitor, ProjectedSolver, vector_field

    class GenericTsit5(diffrax.Tsit5):  # overriding step: diffrax's own stage loop
        def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
            return super().step(terms, t0, t1, y0, args, solver_state, made_jump)

    system = models.TwoMassBelt(v0=1.0, T01=30.0, T02=19.62)
    args = Args(system, jnp.asarray(1e-5), jnp.asarray(60.0), jnp.asarray(120.0), jnp.asarray(1e6))
    terms = diffrax.ODETerm(vector_field)
    # Two copies, mass 1 of copy 0 stuck (at belt speed), the rest slipping.
    q = jnp.asarray([[0.3, 1.0, -0.2, 0.4], [0.1, -0.5, 0.7, 2.0]])
    y = {"q": q, "stuck": jnp.asarray([[1.0, 0.0], [0.0, 0.0]])}
    fast = ProjectedSolver(diffrax.Tsit5(), NullMonitor())
    slow = ProjectedSolver(GenericTsit5(), NullMonitor())
    t0 = jnp.asarray(0.0)
    state = fast.init(terms, t0, t0 + 0.01, y, args)
    fast_step, slow_step = eqx.filter_jit(fast.step), eqx.filter_jit(slow.step)
    y_f, y_s, s_f, s_s = y, y, state, state
    for _ in range(20):
        t1 = t0 + 0.01
        out_f = fast_step(terms, t0, t1, y_f, args, s_f, jnp.asarray(False))
        out_s = slow_step(terms, t0, t1, y_s, args, s_s, jnp.asarray(False))
        _assert_close(out_f[0], out_s[0], rtol=1e-12)
        _assert_close(out_f[1], out_s[1], rtol=1e-7)
        _assert_close(out_f[2]["k"], out_s[2]["k"], rtol=1e-12)
        _assert_close(out_f[3][0][1], out_s[3][0][1], rtol=1e-12)  # FSAL cache
        y_f, s_f, y_s, s_s, t0 = out_f[0], out_f[3], out_s[0], out_s[3], t1
    assert float(y_f["stuck"][0, 0]) == 1.0  # still stuck, moving with the belt
    np.testing.assert_allclose(float(y_f["q"][0, 1]), 1.0, rtol=0, atol=1e-12)


class _HalvedEnd(AbstractWrappingSolver):
    """A user's wrapper: a step of ``solver``, then its end's ``s`` halved."""

    solver: diffrax.AbstractAdaptiveSolver

    def init(self, terms, t0, t1, y0, args):
        return self.solver.init(terms, t0, t1, y0, args)

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        y1, err, dense, state, result = self.solver.step(
            terms, t0, t1, y0, args, solver_state, made_jump
        )
        return {"q": y1["q"], "s": 0.5 * y1["s"]}, err, dense, state, result


def test_a_wrapping_solver_is_the_wrapped_method_around_its_change():
    # The delegated parts are the wrapped solver's. Euler (fixed steps) on the decoupled
    # s' = args s, its end halved after every step: s(n dt) = s0 ((1 + args dt) / 2)^n,
    # up to rounding.
    wrapped = _HalvedEnd(diffrax.Euler())
    assert (
        wrapped.order(TERMS) == 1 and wrapped.interpolation_cls is diffrax.LocalLinearInterpolation
    )
    assert _HalvedEnd(diffrax.Tsit5()).error_order(TERMS) == diffrax.Tsit5().error_order(TERMS)
    with pytest.raises(TypeError):
        AbstractWrappingSolver()  # abstract: no solver of its own
    n, dt = 8, 0.1
    sol = diffrax.diffeqsolve(TERMS, wrapped, 0.0, n * dt, dt, Y0, args=ARGS)
    expected = float(Y0["s"][0]) * ((1 + float(ARGS) * dt) / 2) ** n
    np.testing.assert_allclose(np.asarray(sol.ys["s"])[-1, 0], expected, rtol=1e-12)


class _RootSpring(AbstractForce):
    """A user's force defined only for ``x > -0.3`` (NaN below), zero at ``r = 0``."""

    parameter_info: ClassVar = {"r": ParameterInfo("root stiffness", "N m-1/2")}
    explicit_time: ClassVar[bool] = False
    r: float = 0.0

    def __call__(self, t, x, v):
        return -self.r * jnp.sqrt(x + 0.3)


def test_a_trial_step_outside_the_forces_domain_is_rejected_not_a_failure():
    # The Coulomb oscillator moves in 0 <= x <= 1 (exact reference below), inside the
    # force's domain, but large trial steps of its stuck phases have stages far below
    # x = -0.3 (down to -2936, measured): their NaN state was accepted as the end of
    # the solve ("nonfinite"). Rejected, the step shrinks and the solve goes on. With
    # r = 0 the force is zero where defined: the plain oscillator's solution.
    friction = models.Coulomb(static=1.0, kinetic=0.5)
    with_root = models.SingleMassBelt(m=1.0, k=1.0, friction=friction, forces=(_RootSpring(),))
    v0 = np.array([0.1, 0.3])
    for queue in (True, False):
        ds = ss.classify_grid(with_root, v0=v0, r=0.0, queue=queue)
        np.testing.assert_array_equal(ds.status.values, [0, 0])
        for i, v in enumerate(v0):
            plain = models.SingleMassBelt(m=1.0, k=1.0, v0=float(v), friction=friction)
            exact = reference.reference_indicators(plain)
            np.testing.assert_allclose(ds.amplitude.values[i], exact["A"], rtol=2e-4)
    # A state that is not finite however short the step still ends the solve as
    # ``nonfinite``, within a few dozen steps (tests/test_paths.py has the time-bound
    # one): here the oscillator started at x = -0.5, outside the domain.
    ds = ss.classify_grid(with_root, v0=v0, r=0.0, y0=(-0.5, 0.0))
    np.testing.assert_array_equal(ds.status.values, [2, 2])
    assert (ds.n_steps.values < 100).all()


def test_a_breakaway_between_the_stages_of_a_long_stuck_step_is_found():
    # A forced Coulomb mass: stuck, it moves on a straight line that the step control
    # integrates without error, so its steps grew to seconds, and the forcing passed
    # the static limit between the stages of one step (exact break-away at t = 16.42):
    # the mass stayed stuck until about 20.6 s, its positions then up to 1.1 m off and
    # its amplitude 0.82 against the exact 0.43. Such a step is now rejected.
    law = models.Coulomb(static=1.0, kinetic=0.5)
    forced = models.SingleMassBelt(
        v0=0.1, friction=law, forces=models.HarmonicForcing(F=0.5, Omega=1.3)
    )
    assert forced.explicit_time_dependence()
    exact = reference.solve_exact(forced, None, 40.0)
    assert 16.4 < exact.stick_intervals[0][1][1] < 16.45  # the second break-away
    ts = np.linspace(0.0, 40.0, 801)
    traj = ss.simulate(forced, ts=ts)
    np.testing.assert_allclose(traj.position.values[0], exact.sample(ts)[:, 0], atol=1e-5)
    ds = ss.classify_grid(forced, v0=0.1, t_end=40.0, t_transient=20.0)
    want = reference.reference_indicators(forced, t_end=40.0, t_transient=20.0)
    np.testing.assert_allclose(ds.amplitude.values.ravel(), want["A"], rtol=1e-4)
    # The systems whose forces do not depend on time itself skip the check.
    assert not models.TwoMassBelt().explicit_time_dependence()
    assert not models.SpringBlockChain(3, forces=models.CubicSpring()).explicit_time_dependence()
