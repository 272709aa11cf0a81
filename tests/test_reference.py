"""Tests of the exact reference integrator ``stickslip_jax.testing`` itself.

The reference is checked against closed forms (the Coulomb stick-slip cycle, linear
oscillators, matrix exponentials), against the paper's formulas and against its own
invariants (stick conditions at events).
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

import stickslip_jax.testing as T
from stickslip_jax import models as M
from stickslip_jax.testing import _system

# -- closed forms -----------------------------------------------------------------------


@pytest.mark.parametrize("v0", [0.1, 0.5, 2.0, -0.5])
def test_coulomb_limit_cycle_matches_solve_exact(v0):
    m, k, fs, fk = 1.5, 2.0, 1.0, 0.4
    cycle = T.coulomb_limit_cycle(m, k, fs, fk, v0)
    system = T.ExactSystem(v0, [m], [[k]], None, T.CoulombLaw(fs, fk))
    sol = T.solve_exact(system, (0.0, v0), 12.0 * cycle["period"])  # sticks at once
    assert sol.initial_modes == (T.STICK,)
    breaks = [e for e in sol.events if e.kind.startswith("break")]
    assert {e.kind for e in breaks} == {"break_behind" if v0 > 0 else "break_ahead"}
    assert len(breaks) >= 10
    period = np.diff([e.t for e in breaks])
    np.testing.assert_allclose(period, cycle["period"], rtol=1e-8)
    sticks = np.array([b - a for a, b in sol.stick_intervals[0][1:-1]])
    np.testing.assert_allclose(sticks, cycle["stick_time"], rtol=1e-8)
    np.testing.assert_allclose(period, cycle["stick_time"] + cycle["slip_time"], rtol=1e-8)
    lo, hi = sol.extrema(0, breaks[1].t, breaks[-1].t)
    np.testing.assert_allclose(0.5 * (hi - lo), cycle["amplitude"], rtol=1e-8)
    np.testing.assert_allclose([lo, hi], [cycle["x_min"], cycle["x_max"]], rtol=1e-8)
    # break-away at |k x| = F_s, stick where the mass re-attains the belt speed
    np.testing.assert_allclose(k * sol.sample([breaks[2].t])[0, 0], k * cycle["x_break"])
    x_stick = sol.sample([e.t for e in sol.events if e.kind == "stick"])[:, 0]
    np.testing.assert_allclose(x_stick, cycle["x_stick"], rtol=1e-8, atol=1e-12)


def test_coulomb_limit_cycle_refuses_degenerate_input():
    with pytest.raises(ValueError, match="kinetic < static"):
        T.coulomb_limit_cycle(1.0, 1.0, 1.0, 1.0, 0.5)
    with pytest.raises(ValueError):
        T.coulomb_limit_cycle(1.0, 1.0, 1.0, 0.5, 0.0)


def _state_matrix(masses, K, C):
    """First-order matrix of ``M x'' = -K x - C x'`` for the interleaved state."""
    n = len(masses)
    A = np.zeros((2 * n, 2 * n))
    for i in range(n):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 0::2] = -np.asarray(K)[i] / masses[i]
        A[2 * i + 1, 1::2] = -np.asarray(C)[i] / masses[i]
    return A


@pytest.mark.parametrize("damped", [False, True])
def test_frictionless_two_masses_match_matrix_exponential(damped):
    masses = np.array([4.0, 3.0])
    K = np.array([[19.62, -7.85], [-7.85, 7.85]])
    C = np.array([[0.3, -0.1], [-0.1, 0.2]]) if damped else np.zeros((2, 2))
    y0 = np.array([0.4, -0.2, -0.3, 0.5])
    sol = T.solve_exact(T.ExactSystem(1.0, masses, K, C, None), y0, 30.0)
    assert sol.initial_modes == (T.FREE, T.FREE) and sol.n_events == 0
    A = _state_matrix(masses, K, C)
    ts = np.linspace(0.0, 30.0, 61)
    exact = np.stack([expm(A * t) @ y0 for t in ts])
    np.testing.assert_allclose(sol.sample(ts), exact, rtol=0, atol=1e-9)
    # exact extrema of x_1 against a fine sampling of the closed form
    step = expm(A * 1e-3)
    z = [expm(A * 5.0) @ y0]
    for _ in range(20000):
        z.append(step @ z[-1])
    x1 = np.array(z)[:, 0]
    lo, hi = sol.extrema(0, 5.0, 25.0)
    assert lo <= x1.min() + 1e-9 and hi >= x1.max() - 1e-9
    np.testing.assert_allclose([lo, hi], [x1.min(), x1.max()], atol=1e-6)


def test_forced_damped_two_masses_match_augmented_exponential():
    """Harmonic forcing on mass 2 via the autonomous system with ``(cos, sin)`` states."""
    masses = np.array([2.0, 1.0])
    K = np.array([[3.0, -1.0], [-1.0, 1.0]])
    C = np.array([[0.2, 0.0], [0.0, 0.1]])
    F, Om, ph = 0.7, 1.3, 0.4
    system = T.ExactSystem(0.5, masses, K, C, None, extra=T.HarmonicForce(F, Om, ph, mass=2))
    y0 = np.array([0.1, 0.0, -0.2, 0.3])
    sol = T.solve_exact(system, y0, 25.0)
    A = np.zeros((6, 6))
    A[:4, :4] = _state_matrix(masses, K, C)
    A[3, 4] = F / masses[1]
    A[4, 5], A[5, 4] = -Om, Om
    z0 = np.concatenate([y0, [np.cos(ph), np.sin(ph)]])
    ts = np.linspace(0.0, 25.0, 51)
    exact = np.stack([expm(A * t) @ z0 for t in ts])[:, :4]
    np.testing.assert_allclose(sol.sample(ts), exact, rtol=0, atol=1e-9)


@pytest.mark.parametrize(("c", "F"), [(0.0, 0.5), (0.3, 0.0), (0.3, 0.5), (3.0, 0.5)])
def test_damped_forced_single_mass_matches_linear_oscillator(c, F):
    m, k, Om, ph = 1.5, 2.0, 0.8, 0.3
    extra = T.HarmonicForce(F, Om, ph) if F else None
    system = T.ExactSystem(0.7, [m], [[k]], [[c]], T.Frictionless(), extra=extra)
    sol = T.solve_exact(system, (0.2, -0.1), 30.0)
    ts = np.linspace(0.0, 30.0, 121)
    closed = T.linear_oscillator(m, c, k, 0.2, -0.1, ts, F=F, Omega=Om, phase=ph)
    np.testing.assert_allclose(sol.sample(ts), closed, rtol=0, atol=1e-9)
    # the closed form itself, against the augmented matrix exponential
    A = np.array([[0, 1, 0, 0], [-k / m, -c / m, F / m, 0], [0, 0, 0, -Om], [0, 0, Om, 0]])
    z0 = np.array([0.2, -0.1, np.cos(ph), np.sin(ph)])
    exact = np.stack([expm(A * t) @ z0 for t in ts])[:, :2]
    np.testing.assert_allclose(closed, exact, rtol=0, atol=1e-11)


# -- the paper's two-mass system ----------------------------------------------------------


def test_params_attributes_follow_the_paper():
    p = T.Params(1.0, 30.0, 19.62)
    assert p.masses == (4.0, 3.0) and p.t0 == (30.0, 19.62)
    np.testing.assert_allclose(p.alpha, (0.75 * 30.0 / 4.0, 0.75 * 19.62 / 3.0))
    np.testing.assert_allclose(p.beta, (30.0 / (4 * 4.0**3), 19.62 / (4 * 3.0**3)))
    y = np.array([[0.3, 0.1, -0.2, 0.4], [0.0, 0.0, 1.0, 2.0]])
    x1, x2 = y[:, 0], y[:, 2]
    expected = np.stack([-(11.77 + 7.85) * x1 + 7.85 * x2, 7.85 * (x1 - x2)], axis=-1)
    np.testing.assert_allclose(p.spring_forces(y), expected, rtol=1e-15)
    s = p.exact_system()
    np.testing.assert_allclose(s.applied_forces(y), expected, rtol=1e-15, atol=1e-15)
    w = np.linspace(-3, 3, 7)
    law = 19.62 * np.sign(w) - p.alpha[1] * w + p.beta[1] * w**3
    np.testing.assert_allclose(s.friction(1, w, np.sign(w)), law, rtol=1e-14)


def test_fig7_solution_api(paper_points):
    sol = T.solve_exact(T.Params(*paper_points["fig7"]))
    assert len(sol.stick_intervals) == 2
    np.testing.assert_array_equal(sol.y0, T.DEFAULT_Y0)
    assert sol.sample(np.linspace(0, 120, 7)).shape == (7, 4)
    first = sol.events[0]
    assert sol.modes_at(first.t) == sol.segments[1].modes
    assert sol.segments[1].modes[first.mass] == first.mode_after
    assert sol.modes_at(0.0) == sol.initial_modes
    assert sol.final_modes == sol.segments[-1].modes
    np.testing.assert_array_equal(sol.y_final, sol.segments[-1].y_end)
    with pytest.raises(ValueError):
        sol.extrema(2, 0.0, 1.0)
    with pytest.raises(ValueError):
        sol.sample([121.0])


# -- n masses, laws, forces -------------------------------------------------------------


def test_uncoupled_chain_equals_independent_single_masses():
    chain = M.SpringBlockChain(
        3, v0=0.3, m=(1.0, 2.0, 0.5), k_p=(1.0, 2.0, 3.0), k_c=0.0, c=(0.0, 0.05, 0.0)
    )
    system, y0 = T.exact_system(chain)
    sol = T.solve_exact(system, y0, 50.0)
    ts = np.linspace(0.0, 50.0, 1001)
    ys = sol.sample(ts)
    for i in range(3):
        single = M.SingleMassBelt(
            v0=0.3, m=chain.m[i], k=chain.k_p[i], c=chain.c[i], friction=M.InverseVelocity()
        )
        s1, _ = T.exact_system(single)
        one = T.solve_exact(s1, y0[2 * i : 2 * i + 2], 50.0)
        np.testing.assert_allclose(ys[:, 2 * i : 2 * i + 2], one.sample(ts), atol=1e-8)
        assert len(one.stick_intervals[0]) == len(sol.stick_intervals[i]) >= 2
        np.testing.assert_allclose(
            np.array(one.stick_intervals[0]), np.array(sol.stick_intervals[i]), atol=1e-8
        )


@pytest.mark.parametrize(
    "law",
    [
        M.Stribeck(static=1.0, kinetic=0.5, v_s=0.1),
        M.Stribeck(static=1.0, kinetic=0.5, v_s=0.1, viscous=0.2),
        M.InverseVelocity(static=1.0, delta=3.0),
    ],
    ids=["stribeck", "stribeck-viscous", "inverse-velocity"],
)
def test_stribeck_and_inverse_velocity_single_mass(law):
    system, y0 = T.exact_system(M.SingleMassBelt(v0=0.1, friction=law))
    sol = T.solve_exact(system, y0, 60.0)
    ys = sol.sample(np.linspace(0.0, 60.0, 3001))
    assert np.all(np.isfinite(ys))
    n_stick = len(sol.stick_intervals[0])
    assert n_stick >= 2
    assert sum(e.kind == "stick" for e in sol.events) in (n_stick, n_stick - 1)
    for a, b in zip(sol.segments[:-1], sol.segments[1:], strict=True):  # continuous x, v
        np.testing.assert_allclose(a.y_end, b.y_start, atol=1e-9)
    _check_stick_conditions(system, sol)


def _check_stick_conditions(system, sol):
    """Invariants: a stuck mass moves with the belt under ``|F| <= F_s``; it breaks away
    at ``|F| = F_s``; a mass sticks at ``w = 0`` with ``|F| <= F_s``."""
    fs = system.static_limits
    for e in sol.events:
        tol = 1e-7 * max(1.0, fs[e.mass])
        if e.kind.startswith("break"):
            assert abs(abs(e.force) - fs[e.mass]) < tol
            assert np.sign(e.force) == (1 if e.kind == "break_ahead" else -1)
        elif e.kind == "stick":
            assert abs(e.force) <= fs[e.mass] + tol
    for i, intervals in enumerate(sol.stick_intervals):
        for a, b in intervals:
            ts = np.linspace(a, b, 9)[1:-1]
            ys = sol.sample(ts)
            np.testing.assert_allclose(ys[:, 2 * i + 1], system.v0, rtol=0, atol=1e-12)
            forces = system.applied_forces(ys, ts)[:, i]
            assert np.all(np.abs(forces) <= fs[i] * (1 + 1e-9))


def test_damping_and_forcing_switching_invariants():
    """Time and velocity dependent applied forces (forcing, damping coupling)."""
    forcing = M.HarmonicForcing(F=0.8, Omega=0.9, phase=0.2, mass=1)
    K, C = np.array([[2.0, -1.0], [-1.0, 1.0]]), np.array([[0.2, -0.1], [-0.1, 0.1]])
    model = M.BeltSystem(
        K,
        m=(1.0, 0.7),
        damping=C,
        v0=0.4,
        friction=(M.Coulomb(1.0, 0.6), M.Stribeck()),
        forces=(forcing, M.CubicSpring(k3=0.3, mass=2)),
    )
    system, y0 = T.exact_system(model)
    assert y0 == (0.01, 0.0, 0.01, 0.0)
    sol = T.solve_exact(system, y0, 40.0)
    assert all(len(s) >= 2 for s in sol.stick_intervals)
    _check_stick_conditions(system, sol)


def test_vector_field_paths_agree():
    rng = np.random.default_rng(0)
    n = 3
    K = rng.normal(size=(n, n))
    C = rng.normal(size=(n, n)) * 0.1
    laws = (T.CubicLaw(2.0, 1.5), T.StribeckLaw(1.0, 0.5, 0.2, 0.1), T.Frictionless())
    system = T.ExactSystem(0.6, [1.0, 2.0, 0.5], K, C, laws, extra=T.HarmonicForce(0.3, 1.1))
    shared = T.ExactSystem(0.6, [1.0, 2.0, 0.5], K, C, T.InverseVelocityLaw(1.0, 2.0))
    y = rng.normal(size=2 * n)
    for s in (system, shared):
        for modes in [(1, -1, 2), (0, 1, 2), (-1, 0, 2), (0, 0, 2), (1, 1, 1), (-1, -1, 0)]:
            a = s._field_scalar(modes)(0.7, y)
            b = s._field_vector(modes)(0.7, y)
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


def test_large_chain_vector_path_matches_scalar_path(monkeypatch):
    n = 14
    model = M.SpringBlockChain(
        n, v0=0.2, c=0.05, forces=M.HarmonicForcing(F=0.3, Omega=1.1, mass=1)
    )
    system, _ = T.exact_system(model)
    y0 = np.zeros(2 * n)
    y0[0::2] = 0.3 * np.arange(1, n + 1) / n
    assert n > _system._SCALAR_MAX_N
    vec = T.solve_exact(system, y0, 15.0)
    monkeypatch.setattr(_system, "_SCALAR_MAX_N", 10 * n)
    scal = T.solve_exact(system, y0, 15.0)
    assert vec.n_events == scal.n_events >= 10
    ts = np.linspace(0.0, 15.0, 301)
    np.testing.assert_allclose(vec.sample(ts), scal.sample(ts), atol=1e-8)


# -- the converter ----------------------------------------------------------------------


def test_converter_two_mass_belt_is_params(paper_points):
    v0, T01, T02 = paper_points["fig10"]
    system, y0 = T.exact_system(M.TwoMassBelt(v0=v0, T01=T01, T02=T02))
    assert y0 == T.DEFAULT_Y0
    ref = T.Params(v0, T01, T02).exact_system()
    np.testing.assert_array_equal(system.stiffness, ref.stiffness)
    np.testing.assert_array_equal(system.masses, ref.masses)
    assert system.laws == ref.laws and system.extra is None and system.v0 == v0
    a = T.solve_exact(M.TwoMassBelt(v0=v0, T01=T01, T02=T02))  # models are accepted too
    b = T.solve_exact(T.Params(v0, T01, T02))
    np.testing.assert_array_equal(a.y_final, b.y_final)
    assert [e.t for e in a.events] == [e.t for e in b.events]


def test_converter_chain_is_the_paper_system():
    chain = M.SpringBlockChain(
        2,
        m=(4, 3),
        k_p=(11.77, 0.0),
        k_c=7.85,
        friction=(M.CubicFriction(30, 4), M.CubicFriction(19.62, 3)),
    )
    system, y0 = T.exact_system(chain)
    ref = T.Params(2.5, 30.0, 19.62).exact_system()
    np.testing.assert_allclose(system.stiffness, ref.stiffness, rtol=1e-15)
    np.testing.assert_array_equal(system.masses, ref.masses)
    np.testing.assert_array_equal(system.damping, np.zeros((2, 2)))
    assert system.laws == ref.laws
    assert y0 == (0.01, 0.0, 0.02, 0.0)


def test_converter_single_mass_forces_and_values():
    law = M.Coulomb(static=1.2, kinetic=0.7)
    forces = (M.HarmonicForcing(F=0.5, Omega=2.0, phase=0.1), M.CubicSpring(k3=0.25))
    system, y0 = T.exact_system(
        M.SingleMassBelt(v0=0.3, m=2.0, k=1.5, c=0.1, friction=law, forces=forces)
    )
    assert y0 == (0.0, 0.0) and system.n == 1
    assert system.laws == (T.CoulombLaw(1.2, 0.7),)
    t, x, v = 0.7, 0.4, -0.2
    expected = -1.5 * x - 0.1 * v + 0.5 * np.cos(2.0 * t + 0.1) - 0.25 * x**3
    np.testing.assert_allclose(system.applied_forces([x, v], t), [expected], rtol=1e-14)


def test_converter_refuses_unknown_objects():
    with pytest.raises(TypeError, match="object"):
        T.exact_system(object())
    with pytest.raises(TypeError, match="dict"):
        T.solve_exact({"v0": 1.0})

    class MyLaw(M.Coulomb):
        pass

    with pytest.raises(TypeError, match="MyLaw"):
        T.exact_system(M.SingleMassBelt(friction=MyLaw()))


# -- indicators, separation, packaging --------------------------------------------------


def test_reference_indicators_single_mass_and_twin_components():
    system = T.ExactSystem(0.5, [1.0], [[1.0]], None, T.CoulombLaw(1.0, 0.5))
    ind = T.reference_indicators(system, y0=(0.0, 0.5), t_end=60.0, t_transient=20.0)
    cycle = T.coulomb_limit_cycle(1.0, 1.0, 1.0, 0.5, 0.5)
    assert ind["A"].shape == (1,) and not ind["hyperchaotic"] and not ind["chaotic"][0]
    np.testing.assert_allclose(ind["A"], cycle["amplitude"], rtol=1e-9)
    np.testing.assert_allclose(ind["max_stick_time"], cycle["stick_time"], rtol=1e-8)
    assert ind["stick_class"][0] == T.stick_class(cycle["stick_time"], True)
    assert ind["brief_stick"][0] == (0.5 * cycle["stick_time"] > 0.1 * cycle["amplitude"])
    vel = T.reference_indicators(
        system, y0=(0.0, 0.5), t_end=60.0, t_transient=20.0, twin_components=("v1",)
    )
    assert vel["n_events_twin"] > 0 and vel["D"][0] < 1.0
    with pytest.raises(ValueError, match="x2"):
        T.reference_indicators(
            system, y0=(0.0, 0.5), t_end=30.0, t_transient=10.0, twin_components=("x2",)
        )
    with pytest.raises(ValueError, match="y0"):
        T.solve_exact(system)


def test_separation_growth_regular_and_chaotic(paper_points):
    ts = np.linspace(0.0, 200.0, 21)
    d_reg = T.separation_growth(T.Params(*paper_points["fig9"]), None, 1e-8, 200.0, ts)
    d_cha = T.separation_growth(T.Params(*paper_points["fig7"]), None, 1e-8, 200.0, ts)
    assert d_reg.shape == d_cha.shape == (21,)
    np.testing.assert_allclose([d_reg[0], d_cha[0]], 1e-8, rtol=1e-6)
    assert d_reg.max() < 1e-7  # a stable periodic orbit: no growth
    assert d_cha[-5:].max() > 1e3 * 1e-8  # exponential growth (lambda_1 ~ 0.04 here)
    vec = np.zeros(4)
    vec[1] = 1e-8
    d_vel = T.separation_growth(T.Params(*paper_points["fig9"]), None, vec, 10.0, [0.0, 10.0])
    np.testing.assert_allclose(d_vel[0], 1e-8, rtol=1e-6)


def test_stick_class_thresholds():
    assert [T.stick_class(t, True) for t in (0.1, 0.5, 1.9, 2.0, 4.9, 5.0)] == [1, 2, 2, 3, 3, 4]
    assert T.stick_class(3.0, False) == 0


def test_importing_the_reference_imports_no_jax():
    pkg = Path(T.__file__).resolve().parents[1]
    code = (
        "import sys, types\n"
        "pkg = types.ModuleType('stickslip_jax')\n"
        f"pkg.__path__ = [{str(pkg)!r}]\n"
        "sys.modules['stickslip_jax'] = pkg\n"
        "import stickslip_jax.testing as T\n"
        "T.reference_indicators(T.Params(2.5, 30.0, 19.62), t_end=4.0, t_transient=1.0)\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'jaxlib'))\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
