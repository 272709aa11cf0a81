"""Forcings faster than a stuck mass's steps: the step cap and the exact reference.

A stuck mass moves with the belt on a straight line, which the step control integrates
without error, so its steps grow long; a forcing can pass the static limit and come
back inside one step. The solvers cap the steps at an eighth of the system's
``time_scale()`` (a forcing's period), look for a break-away between the samples of a
held step, and reject a step over which a slipping mass's velocity touches the belt's
and comes back (a hidden stick); the exact reference caps DOP853's steps at a 32nd of
the forcing period.
"""

from __future__ import annotations

import math
import warnings
from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import stickslip_jax as ss
import stickslip_jax.api._classify as classify
from stickslip_jax import models, numerics, testing as reference
from stickslip_jax.numerics._solver import _end_slopes

LAW = models.Coulomb(static=1.0, kinetic=0.5)
# Omega = 20 rad/s: a period of 0.31 s. Started at belt speed at x = 0, the mass sticks
# while |-k x + F cos(Omega t)| <= 1 with x = v0 t.
V0, F, OMEGA = 0.1, 0.4, 20.0
Y0 = (0.0, V0)


def _forced(omega=OMEGA, force=None):
    force = models.HarmonicForcing(F=F, Omega=omega) if force is None else force
    return models.SingleMassBelt(v0=V0, friction=LAW, forces=force)


def _first_breakaway() -> float:
    """The first break-away of the stuck mass from its closed-form force alone: the
    first zero of ``1 - |F(t)|`` with ``F(t) = -v0 t + F cos(Omega t)`` (k = 1),
    bracketed on a grid of 1e-4 s and refined by Brent's method."""

    def margin(t):
        return 1.0 - np.abs(-V0 * t + F * np.cos(OMEGA * t))

    ts = np.arange(0.0, 20.0, 1e-4)
    j = int(np.argmax(margin(ts) < 0))
    assert j > 0
    return brentq(margin, ts[j - 1], ts[j], xtol=1e-14)


def test_the_reference_finds_a_breakaway_shorter_than_its_steps():
    # The excursion past the static limit lasts about 0.05 s at t = 6.1; DOP853's stuck
    # steps without a cap spanned it (the old default `max_step = inf`: the mass stayed
    # stuck until 6.72 s, its positions later up to 0.41 m off).
    t_break = _first_breakaway()
    assert 6.0 < t_break < 6.2
    exact = reference.solve_exact(_forced(), Y0, 12.0)
    (first, *_) = exact.stick_intervals[0]
    assert first[0] == 0.0
    assert abs(first[1] - t_break) < 1e-9
    assert exact.system.forcing_period == 2 * math.pi / OMEGA
    # A system without a forcing period keeps DOP853's steps unlimited.
    assert reference.exact_system(models.TwoMassBelt())[0].forcing_period is None


def test_time_scales_of_the_systems():
    assert models.TwoMassBelt().time_scale() is None
    assert models.SingleMassBelt(forces=models.CubicSpring()).time_scale() is None
    assert numerics.max_step(models.TwoMassBelt(), jnp.float64) is None
    forces = (models.CubicSpring(), models.HarmonicForcing(Omega=-4.0), models.HarmonicForcing())
    chain = models.SpringBlockChain(3, forces=forces)
    np.testing.assert_allclose(chain.time_scale(), 2 * math.pi / 4.0, rtol=1e-15)
    np.testing.assert_allclose(
        numerics.max_step(chain, jnp.float64), 2 * math.pi / 4.0 / 8, rtol=1e-15
    )
    belt = models.BeltSystem(np.eye(2), forces=models.HarmonicForcing(Omega=0.0))
    assert float(belt.time_scale()) == math.inf
    # A time scale that is not positive is refused before anything is traced.
    with pytest.raises(ValueError, match=r"time_scale\(\) must be positive"):
        ss.simulate(_forced(force=UsersForcing(Omega=-1.0)), ts=[0.0, 1.0])


def test_a_time_dependent_force_without_a_time_scale_is_warned_about_once():
    """A user's forcing that declares no period gets no step cap (a stuck mass can step
    over its break-aways): its class is warned about when its first instance is made.
    The built-in forces and systems, and classes that declare either a time scale or
    no explicit time dependence, are not."""

    class Undeclared(models.AbstractForce):
        parameter_info: ClassVar = {"F": models.ParameterInfo("amplitude", "N")}
        F: float = 1.0

        def __call__(self, t, x, v):
            return self.F * jnp.cos(20.0 * t) * jnp.ones_like(x)

    with pytest.warns(models.TimeScaleWarning, match=r"Undeclared .* declares no time_scale"):
        force = Undeclared()
    assert numerics.max_step(_forced(force=force), jnp.float64) is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Undeclared(F=2.0)  # once per class
        models.TwoMassBelt(), models.SpringBlockChain(2, forces=models.CubicSpring())
        models.BeltSystem(np.eye(2), forces=models.HarmonicForcing()), _forced()

        class Ramp(Undeclared):
            def time_scale(self):
                return None

        class StateOnly(Undeclared):
            explicit_time: ClassVar[bool] = False

        Ramp(), StateOnly()

    class Own(models.AbstractBeltSystem):
        parameter_info: ClassVar = {"v0": models.ParameterInfo("belt velocity", "m s-1")}
        v0: float = 0.5
        n = 1

        def belt_velocity(self):
            return jnp.asarray(self.v0)

        def masses(self):
            return jnp.ones((1,))

        def applied_forces(self, t, x, v):
            return -x

        def friction(self):
            return LAW

        def initial_state(self):
            return (0.0, 0.0)

    with pytest.warns(models.TimeScaleWarning, match=r"Own .* explicit_time_dependence\(\)"):
        Own()

    class Autonomous(Own):
        def explicit_time_dependence(self):
            return False

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Autonomous()
    # No built-in class was ever warned about, in this process (any test before).
    warned = {cls.__name__ for cls in models._time_scale._WARNED}
    assert warned >= {"Undeclared", "Own"}
    assert not warned & {name for name in dir(models) if isinstance(getattr(models, name), type)}


class UsersForcing(models.AbstractForce):
    """A harmonic forcing written as a user would, with its period declared."""

    parameter_info: ClassVar = {
        "F": models.ParameterInfo("amplitude", "N"),
        "Omega": models.ParameterInfo("angular frequency", "rad s-1"),
    }
    F: float = 1.0
    Omega: float = 1.0

    def __call__(self, t, x, v):
        return self.F * jnp.cos(self.Omega * t) * jnp.ones_like(x)

    def time_scale(self):
        return 2 * jnp.pi / self.Omega


def test_a_forcing_faster_than_a_stuck_step_is_resolved():
    # Without the cap the stuck steps grew to seconds and stepped over break-aways:
    # positions 0.29 m off the exact solution. Without the hidden-stick check the mass
    # reached the belt speed tangentially at t = 17.368 s, overshot it by 9e-5 m/s and
    # came back inside one step, and slipped on where it sticks: 2.6e-3 m off.
    ts = np.linspace(0.0, 40.0, 4001)
    exact = reference.solve_exact(_forced(), Y0, 40.0)
    # A user's own forcing, declaring its period, is resolved as the built-in one.
    users = _forced(force=UsersForcing(F=F, Omega=OMEGA))
    traj = ss.simulate(users, y0=Y0, ts=ts)
    np.testing.assert_allclose(traj.position.values[0], exact.sample(ts)[:, 0], atol=1e-5)
    # The cap follows a swept frequency point by point. At Omega = 30 the forcing passes
    # the limit for 1.5 ms at t = 19.58 (a 140th of its period, between two of the
    # break-away check's samples: found by the parabola through them; without it the
    # amplitude was 0.6 % off).
    omegas = (1.3, OMEGA, 30.0)
    ds = ss.classify_grid(_forced(), Omega=omegas, y0=Y0, t_end=40.0, t_transient=20.0)
    for i, omega in enumerate(omegas):
        want = reference.reference_indicators(_forced(omega), y0=Y0, t_end=40.0, t_transient=20.0)
        np.testing.assert_allclose(ds.amplitude.values[i], want["A"], rtol=1e-4)
        point = ds.isel(Omega=i)
        np.testing.assert_allclose(point.max_stick_time.values, want["max_stick_time"], atol=5e-4)
        np.testing.assert_array_equal(point.stick_count.values, want["stick_count"])
        np.testing.assert_array_equal(point.stick_class.values, want["stick_class"])
        np.testing.assert_array_equal(point.chaotic.values, want["chaotic"])


def test_the_step_checks_are_part_of_the_configuration(tmp_path, monkeypatch):
    """A Dataset names the checks its solves made beyond the error control: none for the
    paper's system, the hidden-stick check for an unforced Coulomb mass, all three for
    a forced one. A store written without them (by the library before them, whose
    forced results differ) is refused, not resumed with mixed results."""
    assert numerics.step_checks(models.TwoMassBelt()) == {}
    unforced = models.SingleMassBelt(v0=V0, friction=LAW)
    assert set(numerics.step_checks(unforced)) == {"stick_check"}
    assert set(numerics.step_checks(_forced())) == {"step_limit", "breakaway_check", "stick_check"}
    kw = {"Omega": (1.3, OMEGA, 30.0), "y0": Y0, "t_end": 40.0, "t_transient": 20.0}
    ds = ss.classify_grid(_forced(), **kw)
    assert ds.attrs["step_limit"] == f"time_scale/{numerics.STEPS_PER_TIME_SCALE}"
    assert {"breakaway_check", "stick_check"} <= set(ds.attrs)
    assert "step_limit" in ss.simulate(_forced(), y0=Y0, t_end=1.0).attrs
    with monkeypatch.context() as m:
        m.setattr(classify, "step_checks", lambda system: {})  # the library before them
        ss.classify_grid(_forced(), **kw, store=tmp_path / "old")
    with pytest.raises(ss.StoreError, match=r"numerics\.step_limit: .*-> 'time_scale/8'"):
        ss.classify_grid(_forced(), **kw, store=tmp_path / "old")
    stored = ss.classify_grid(_forced(), **kw, store=tmp_path / "new")
    np.testing.assert_array_equal(stored.amplitude.values, ds.amplitude.values)


@pytest.mark.parametrize(
    "solver",
    [diffrax.Tsit5(), diffrax.Dopri8(), diffrax.Bosh3(), diffrax.Heun(), diffrax.Ralston()],
    ids=lambda s: type(s).__name__,
)
def test_the_hidden_stick_checks_end_slopes_are_the_fields(solver):
    # The hidden-stick check interpolates the relative velocity from the step's end
    # slopes: the first and last stages of an FSAL method, else the vector field at the
    # ends. Both against h f at the ends, from the vector field itself.
    def field(t, y, args):
        q = y["q"]
        dq = jnp.stack([q[:, 1], -q[:, 0] - 0.2 * q[:, 1] + jnp.cos(3 * t)], axis=-1)
        return {"q": dq, "stuck": jnp.zeros_like(y["stuck"])}

    terms = diffrax.ODETerm(field)
    y0 = {"q": jnp.asarray([[0.3, -0.1]]), "stuck": jnp.zeros((1, 1))}
    t0, t1 = 0.2, 0.25
    state = solver.init(terms, t0, t1, y0, None)
    y1, _, dense, _, _ = solver.step(terms, t0, t1, y0, None, state, False)
    slope0, slope1 = _end_slopes(solver, terms, t0, t1, y0, y1, None, dense)
    h = t1 - t0
    np.testing.assert_allclose(slope0, h * field(t0, y0, None)["q"], rtol=1e-12)
    np.testing.assert_allclose(slope1, h * field(t1, y1, None)["q"], rtol=1e-12)


@pytest.mark.slow
@pytest.mark.parametrize(
    "law",
    [models.Stribeck(), models.Coulomb(static=1.0, kinetic=0.6)],
    ids=lambda law: type(law).__name__,
)
def test_a_forced_chain_converges_to_the_exact_solution(law):
    # Three blocks, the middle one forced at Omega = 25 rad/s (period 0.25 s), 60 s:
    # at tight settings the positions converge to the exact solution (measured 1.4e-7
    # and 7.7e-9; at the defaults 1.6e-4 and 4.2e-6, the band's error). Without the step
    # cap and the hidden-stick check the Coulomb chain was 0.14 m off.
    force = models.HarmonicForcing(F=0.5, Omega=25.0, mass=2)
    chain = models.SpringBlockChain(3, v0=0.3, friction=law, forces=force)
    ts = np.linspace(0.0, 60.0, 6001)
    exact = reference.solve_exact(chain, None, 60.0).sample(ts)[:, 0::2].T
    tight = ss.Numerics(rtol=1e-11, atol=1e-11, regularisation=1e-8)
    traj = ss.simulate(chain, ts=ts, numerics=tight)
    np.testing.assert_allclose(traj.position.values, exact, atol=1e-6)


@pytest.mark.slow
def test_the_gradient_with_respect_to_a_forcing_frequency():
    # jax.grad of a forced mass's amplitude with respect to Omega (no gradient flows
    # through the step cap) against central differences of the exact solution
    # (measured: -2.2691 against -2.2703).
    def system(omega):
        force = models.HarmonicForcing(F=F, Omega=omega)
        return models.SingleMassBelt(v0=V0, friction=LAW, forces=force)

    window = {"t_end": 40.0, "t_transient": 20.0}
    grad = jax.grad(lambda om: ss.amplitudes(system=system(2.0), Omega=om, **window)[0])(2.0)

    def exact(omega):
        return reference.reference_indicators(system(omega), **window)["A"][0]

    h = 1e-4
    np.testing.assert_allclose(grad, (exact(2.0 + h) - exact(2.0 - h)) / (2 * h), rtol=2e-3)
