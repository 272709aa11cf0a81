"""Chaos indicators (issue 6): Lyapunov exponents, the phase-aware twin test, the 0-1
test, their agreement, and the Dataset contract of their variables.

Reference values come from systems with known exponents (Lorenz, linear oscillators),
from known series (logistic map, sinusoids) and, for the stick-slip model, from the
exact event-driven integrator of ``stickslip_jax.testing`` -- never from the code under
test.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr

import stickslip_jax as ss
from stickslip_jax import testing as reference
from stickslip_jax.indicators import (
    hausdorff_polyline,
    phase_aligned_divergence,
    resolve_indicators,
)
from stickslip_jax.indicators._benettin import DEFAULT_LYAPUNOV_DURATION
from stickslip_jax.indicators._orbit import recurrence_period

ALL = ("twin", "lyapunov", "orbit", "zero_one")
ALPHA = 1.0 / 3.0

# The paper's points (conftest.paper_points): Fig. 7 chaotic; Figs. 9, 10, 11a regular.
FIG7 = (1.0, 30.0, 19.62)
REGULAR = [(2.5, 30.0, 19.62), (1.5, 0.5, 19.62), (1.4, 29.43, 40.0)]
#: Strongly chaotic point of the section T02 = 19.62 (largest Lyapunov exponent
#: about 0.15 s-1 on the coarse section of benchmarks/indicators.py).
STRONG = (1.0, 25.0, 19.62)
#: Phase-shift points (see test_phase_shift_*), found on the coarse sections of
#: benchmarks/indicators.py and checked with the exact reference: the exact twin
#: settles on the nominal's stable limit cycle with a constant phase shift, so the
#: time-aligned test calls them chaotic. Point and start of a 60 s window in which the
#: exact motion is periodic to 1e-6 (periods 9.649 s, 25.094 s, 26.097 s).
LATE_PHASE_SHIFT = [
    ((2.2, 29.43, 45.0), 340.0),
    ((1.3, 29.43, 20.0), 540.0),
    ((0.4, 5.0, 19.62), 540.0),
]
#: Of those, the points where this already holds in the paper's window [60, 120] s.
PHASE_SHIFT = [(2.2, 29.43, 45.0)]


# --------------------------------------------------------------------------------------
# Generic Lyapunov exponent
# --------------------------------------------------------------------------------------


def lorenz(t, y, args):
    sigma, rho, beta = 10.0, 28.0, 8.0 / 3.0
    return jnp.stack([sigma * (y[1] - y[0]), y[0] * (rho - y[2]) - y[1], y[0] * y[1] - beta * y[2]])


def test_lyapunov_lorenz():
    # Known largest exponent of the Lorenz system: 0.9056 (e.g. Sprott, Chaos and
    # Time-Series Analysis, 2003). Finite-time estimates over 500 time units scatter by
    # about 0.02 between initial conditions; vmapped over two of them.
    fn = jax.jit(
        jax.vmap(
            lambda y0: ss.lyapunov_exponent(
                lorenz, y0, t_transient=10.0, t_end=510.0, rtol=1e-9, atol=1e-9
            )
        )
    )
    lam = np.asarray(fn(jnp.array([[1.0, 1.0, 1.0], [-3.0, 2.0, 20.0]])))
    np.testing.assert_allclose(lam, 0.906, atol=0.03)


@pytest.mark.parametrize("zeta", [0.0, 0.1, 0.5])
def test_lyapunov_linear_oscillator(zeta):
    # x'' + 2 zeta omega x' + omega^2 x = 0 (underdamped): lambda = -zeta omega exactly.
    omega = 2.0

    def osc(t, y, args):
        return jnp.stack([y[1], -2 * zeta * omega * y[1] - omega**2 * y[0]])

    lam = ss.lyapunov_exponent(
        osc, jnp.array([1.0, 0.0]), t_transient=5.0, t_end=205.0, renormalisation=0.5
    )
    # Finite-time bias: ln(ratio of the separation's norm over one cycle) / 200.
    assert abs(float(lam) + zeta * omega) < 0.01


def test_lyapunov_of_steady_sliding_is_the_damping_rate():
    """A damped mass sliding steadily on a Coulomb contact (its velocity never reaches
    the belt's) decays as the linear oscillator ``x'' = -k (x - 1) - c x'``: lambda =
    -c / (2 m) = -0.1 s-1. At a separation of 1e-8 against the solve's 1e-10 tolerance
    the long steps on the equilibrium gave -0.094."""
    system = ss.models.SingleMassBelt(c=0.2, friction=ss.models.Coulomb(static=1.0, kinetic=1.0))
    ds = ss.classify_grid(
        system, v0=1.0, y0=(1.2, 0.0), t_end=20.0, t_transient=10.0, indicators="lyapunov"
    )
    assert int(ds.status) == 0 and int(ds.lyapunov_status) == 0
    np.testing.assert_allclose(float(ds.lyapunov), -0.1, rtol=2e-3)


def test_lyapunov_exponent_validates_arguments():
    with pytest.raises(ValueError, match="1-D"):
        ss.lyapunov_exponent(lorenz, jnp.ones((1, 3)), t_transient=1.0, t_end=2.0)
    with pytest.raises(ValueError, match="t_transient < t_end"):
        ss.lyapunov_exponent(lorenz, jnp.ones(3), t_transient=2.0, t_end=2.0)
    with pytest.raises(ValueError, match="renormalisation"):
        ss.lyapunov_exponent(lorenz, jnp.ones(3), t_transient=1.0, t_end=2.0, renormalisation=0)


# --------------------------------------------------------------------------------------
# Generic 0-1 test
# --------------------------------------------------------------------------------------

CS = jnp.linspace(0.7, 2.4, 40)


def logistic(n, r=4.0, x=0.3):
    out = np.empty(n)
    for i in range(n):
        x = r * x * (1 - x)
        out[i] = x
    return out


def test_zero_one_logistic_map_is_chaotic():
    assert float(ss.zero_one_test(jnp.asarray(logistic(2000)), CS)) > 0.95


@pytest.mark.parametrize(
    "series",
    [
        lambda n: np.sin(0.37 * n),  # periodic (incommensurate with the frequencies c)
        lambda n: np.sin(0.37 * n) + 0.5 * np.cos(np.sqrt(2.0) * n),  # quasi-periodic
        lambda n: logistic(n.size, r=3.5),  # period-4 orbit of the logistic map
    ],
)
def test_zero_one_regular_series(series):
    phi = jnp.asarray(series(np.arange(2000.0)))
    assert float(ss.zero_one_test(phi, CS)) < 0.05


def test_zero_one_validates_ncut():
    with pytest.raises(ValueError, match="ncut"):
        ss.zero_one_test(jnp.zeros(100), CS, ncut=100)


def test_zero_one_of_a_series_is_independent_of_its_batch():
    """The indicator's K of one point's series is the same, bit for bit, in a batch of 1
    or of any width (a sweep's chunk): under a plain ``vmap`` the FFT and the sums
    round differently with the width (by up to 1e-15 on these series). The whole
    indicator through ``classify_grid`` in chunks of 1 and 3:
    ``test_batch.py::test_every_indicator_is_independent_of_the_chunk_size`` (slow)."""
    from stickslip_jax.indicators._zero_one import (
        _point_by_point,
        _zero_one_per_oscillator,
        zero_one_frequencies,
    )

    cs = zero_one_frequencies(100, 0, jnp.float64)
    batched = jax.jit(jax.vmap(_point_by_point(_zero_one_per_oscillator), in_axes=(0, None)))
    # Random walks of 3 oscillators: K near 1, its sums far from round numbers.
    series = jnp.asarray(np.random.default_rng(0).standard_normal((8, 60, 3)).cumsum(axis=1))
    alone = np.stack([np.asarray(batched(series[i : i + 1], cs))[0] for i in range(8)])
    for width in (3, 8):
        together = np.asarray(batched(series[:width], cs))
        np.testing.assert_array_equal(together, alone[:width], err_msg=str(width))


# --------------------------------------------------------------------------------------
# Phase-aligned divergence on synthetic signals
# --------------------------------------------------------------------------------------


def test_phase_aligned_divergence_recovers_a_shift():
    t = np.arange(1201) * 0.05
    period = 3.7
    nominal = np.stack([np.sin(2 * np.pi * t / period), np.cos(4 * np.pi * t / period)], -1)
    shift = 1.23  # twin(t) = nominal(t + shift)
    twin = np.stack(
        [np.sin(2 * np.pi * (t + shift) / period), np.cos(4 * np.pi * (t + shift) / period)], -1
    )
    div, s = phase_aligned_divergence(jnp.asarray(nominal), jnp.asarray(twin), jnp.ones(2), 120)
    assert float(jnp.max(div)) < 0.01
    # The smallest shift, not shift + k * period.
    assert abs(float(s) * 0.05 - shift) < 0.01
    # A time-aligned comparison would be far off; a random twin is not aligned.
    rng = np.random.default_rng(0)
    noise = jnp.asarray(rng.uniform(-1, 1, nominal.shape))
    div, _ = phase_aligned_divergence(jnp.asarray(nominal), noise, jnp.ones(2), 120)
    assert float(jnp.min(div)) > 0.5


def test_recurrence_period_is_the_period_not_the_first_lag_within_the_tolerance():
    # A sine of period 8.976 s sampled every 0.0667 s: r(L) = 2 |sin(pi (L - P) / P)|
    # first falls below 0.2 at L = P - 0.286 s (8.733 s, what orbit_period reported).
    period, dt = 2 * np.pi / 0.7, 80.0 / 1200
    t = np.arange(1201) * dt
    x = jnp.asarray(np.stack([np.sin(2 * np.pi * t / period)], -1))
    first, best = recurrence_period(x, jnp.ones(1), 0.2, 600, best=True)
    assert abs(int(first) * dt - 8.733) < 0.01
    assert abs(float(best) * dt - period) < 1e-3
    assert int(recurrence_period(x, jnp.ones(1), 0.2, 600)) == int(first)


def test_orbit_period_against_the_analytic_periods():
    """``orbit_period`` of a Coulomb stick-slip cycle and of a forced linear oscillator
    (analytic periods 7.5558 s and 2 pi / Omega): they were 2-3 % short (7.40 and
    8.733 s for 8.976 s), the first lag within ``period_tolerance``."""
    # One structure for both (a Coulomb contact and a harmonic force): one compilation.
    forced = ss.models.SingleMassBelt(
        c=0.2,
        friction=ss.models.Coulomb(static=0.0, kinetic=0.0),
        forces=(ss.models.HarmonicForcing(F=1.0, Omega=0.7),),
    )
    ds = ss.classify_grid(
        forced, v0=np.array([0.3]), c=0.0, static=1.0, kinetic=0.5, F=0.0, indicators="orbit"
    )
    cycle = reference.coulomb_limit_cycle(1.0, 1.0, 1.0, 0.5, 0.3)["period"]
    np.testing.assert_allclose(ds.orbit_period.values, [cycle], atol=0.01)
    omega = np.array([0.7, 1.3])
    ds = ss.classify_grid(forced, v0=np.array([0.5]), Omega=omega, indicators="orbit")
    np.testing.assert_allclose(ds.orbit_period.values.ravel(), 2 * np.pi / omega, atol=0.01)
    assert ds.orbit_period.attrs["units"] == "s"


def test_hausdorff_polyline():
    # metric="set" of OrbitTest: orbits as sets, insensitive to the phase.
    t = np.linspace(0.0, 2 * np.pi, 400)
    circle = np.stack([np.cos(t), np.sin(t)], -1)
    shifted = np.stack([np.cos(t + 1.0), np.sin(t + 1.0)], -1)
    assert float(hausdorff_polyline(jnp.asarray(circle), jnp.asarray(shifted))) < 1e-3
    bigger = 1.1 * circle
    d = float(hausdorff_polyline(jnp.asarray(circle), jnp.asarray(bigger)))
    assert abs(d - 0.1) < 1e-3


# --------------------------------------------------------------------------------------
# Model: all four indicators at the paper's points
# --------------------------------------------------------------------------------------


def run_points(points, **kwargs):
    """``classify_grid`` at each (v0, T01, T02) point (one point per call: one chunk
    shape, so one compilation per indicator selection)."""
    return {p: ss.classify_grid(v0=p[0], T01=p[1], T02=p[2], **kwargs) for p in points}


@pytest.fixture(scope="module")
def model():
    """All four indicators at the paper's points, the strong and phase-shift points."""
    return run_points([FIG7, STRONG, *REGULAR, *PHASE_SHIFT], indicators=ALL)


def test_all_points_ok(model):
    for p, ds in model.items():
        assert int(ds.status) == 0, p


def test_lyapunov_periodic_points_near_zero(model):
    # Over the default 300 s after the transient, periodic orbits give |lambda| of a
    # few 1e-3 s-1 (the finite-time bias of the flow direction); at most 0.01.
    for p in REGULAR:
        lam = float(model[p].lyapunov)
        assert -0.05 < lam < 0.006, (p, lam)


def test_lyapunov_chaotic_points_positive(model):
    assert float(model[FIG7].lyapunov) > 0.025
    assert float(model[STRONG].lyapunov) > 0.08


def exact_separation_rate(point, t_end=300.0, d0=1e-9):
    """Growth rate [1/s] of a small separation between two exact solutions.

    Nominal from the paper's y0 and a copy ``d0 (1, 1, 1, 1) / 2`` away, both solved
    exactly; fit of ``ln max |y - y~|`` over 30 s windows from 60 s on, while the
    separation is below 1e-3 (linear regime).
    """
    params = reference.Params(*point)
    nominal = reference.solve_exact(params, reference.DEFAULT_Y0, t_end)
    other = reference.solve_exact(params, np.array(reference.DEFAULT_Y0) + 0.5 * d0, t_end)
    ts = np.arange(0.0, t_end, 0.01)
    d = np.linalg.norm(nominal.sample(ts) - other.sample(ts), axis=1)
    starts = np.arange(60.0, t_end - 29.0, 30.0)
    logs = np.log([d[(ts >= a) & (ts < a + 30.0)].max() for a in starts])
    keep = np.cumprod(logs < np.log(1e-3)).astype(bool)
    return np.polyfit(starts[keep] + 15.0, logs[keep], 1)[0]


def test_lyapunov_signs_agree_with_exact_reference(model):
    # The exact reference: a 1e-9 separation does not grow at the periodic points and
    # grows at > 0.03 s-1 at the chaotic ones (Fig. 7: about 0.055 s-1).
    for p in REGULAR:
        assert abs(exact_separation_rate(p)) < 0.005, p
        assert float(model[p].lyapunov) < 0.006, p
    for p in (FIG7, STRONG):
        assert exact_separation_rate(p) > 0.03, p
        assert float(model[p].lyapunov) > 0.025, p
    # The strongly chaotic point is the more chaotic one by both (exact separation
    # rates 0.158 and 0.044 s-1).
    assert exact_separation_rate(STRONG) > 2 * exact_separation_rate(FIG7)
    assert float(model[STRONG].lyapunov) > 1.5 * float(model[FIG7].lyapunov)


@pytest.mark.slow
@pytest.mark.parametrize("point", [FIG7, STRONG])
def test_lyapunov_values_against_exact_benettin(point):
    """Over 1000 s after the transient the library's exponent and Benettin's on the
    exact flow agree within 30 % (measured: Fig. 7 0.0576 and 0.0575 s-1, the strong
    point 0.118 and 0.104 s-1; over 300 s 0.052 / 0.038 and 0.122 / 0.085: finite-time
    exponents of a chaotic flow spread that much)."""
    ds = ss.classify_grid(
        v0=point[0], T01=point[1], T02=point[2], indicators=(ss.LyapunovExponent(time=1060.0),)
    )
    exact = reference.benettin_exponent(
        reference.Params(*point), reference.DEFAULT_Y0, 1000.0, segment=10.0
    )
    np.testing.assert_allclose(float(ds.lyapunov), exact, rtol=0.3)


def test_twin_and_orbit_verdicts_at_paper_points(model):
    for p in (FIG7, STRONG):
        ds = model[p]
        assert ds.chaotic.values.all(), p
        # Clearly positive Lyapunov exponent: the phase-aware test still calls chaos.
        assert ds.orbit_chaotic.values.any(), p
        assert (ds.orbit_divergence.values > 2 * ALPHA).any(), p
    for p in REGULAR:
        ds = model[p]
        assert not ds.chaotic.values.any(), p
        assert not ds.orbit_chaotic.values.any(), p
        # O_i <= D_i up to the sampling and the 1e-3 preference for small shifts.
        assert (ds.orbit_divergence.values <= ds.divergence.values + 2e-3).all(), p
        assert abs(float(ds.orbit_phase_shift)) < 0.5, p


def test_zero_one_periodic_and_chaotic_points(model):
    for p in REGULAR:
        assert (model[p].zero_one.values < 0.15).all(), p
    assert (model[STRONG].zero_one.values > 0.8).all()
    assert model[FIG7].zero_one.values.max() > 0.8


# --------------------------------------------------------------------------------------
# Phase-shift points, from the exact reference
# --------------------------------------------------------------------------------------


def exact_maxima(sol, i, lo, hi):
    """Times and values of the local maxima of x_i of an exact solution in [lo, hi]."""
    ts, xs = [], []
    for seg in sol.segments:
        for t, x in zip(seg.vzero_t[i], seg.vzero_x[i], strict=True):
            if lo <= t <= hi:
                near = sol.sample([max(t - 1e-4, 0.0), min(t + 1e-4, sol.t_end)])[:, 2 * i]
                if x >= near.max():
                    ts.append(t)
                    xs.append(x)
    return np.array(ts), np.array(xs)


def exact_phase_shift_case(point, t_transient, t_end):
    """The exact reference at ``point``: D_i, and the period and phase shift of the
    limit cycle shared by nominal and twin (``None`` if the window is not periodic)."""
    params = reference.Params(*point)
    ref = reference.reference_indicators(
        params, t_end=t_end, t_transient=t_transient, dt_sample=1e-2
    )
    y_twin = np.array(reference.DEFAULT_Y0)
    y_twin[0] += 0.005 * ref["A"][0]
    y_twin[2] += 0.005 * ref["A"][1]
    nominal = reference.solve_exact(params, reference.DEFAULT_Y0, t_end)
    twin = reference.solve_exact(params, y_twin, t_end)
    periods, shifts, on_orbit = [], [], []
    for i in range(2):
        tn, xn = exact_maxima(nominal, i, t_transient, t_end)
        tt, xt = exact_maxima(twin, i, t_transient, t_end)
        p = next(
            (p for p in range(1, len(xn) // 2 + 1) if np.max(np.abs(xn[p:] - xn[:-p])) < 1e-6),
            None,
        )
        if p is None:
            return ref, None
        periods.append(tn[p] - tn[0])
        # Every maximum of the twin is one of the nominal's, to 1e-6.
        on_orbit.append(np.max(np.min(np.abs(xt[:, None] - xn[None, :]), axis=1)))
        # twin(t) = nominal(t + tau): the nominal's maximum matching the twin's first one.
        k = int(np.argmin(np.abs(xn - xt[0])))
        shifts.append(tn[k] - tt[0])
    return ref, {
        "period": np.array(periods),
        "shift": np.array(shifts),
        "on_orbit": on_orbit,
        "nominal": nominal,
        "twin": twin,
    }


def exact_aligned_divergence(cyc, tau, ts, amplitude):
    """``max |x_i(t + tau) - x~_i(t)| / A_i`` of the exact solutions over ``ts``."""
    nominal, twin = cyc["nominal"], cyc["twin"]
    period = cyc["period"][0]
    # Shift by whole periods so that t + tau stays inside the exact nominal solution.
    tau = tau - period * np.ceil((ts[-1] + tau - nominal.t_end) / period).clip(0)
    tau = tau + period * np.ceil((ts[0] + tau) / -period).clip(0)
    a = nominal.sample(ts + tau)[:, 0::2]
    b = twin.sample(ts)[:, 0::2]
    return np.max(np.abs(a - b), axis=0) / amplitude


def mod_period(tau, period):
    return (tau + period / 2) % period - period / 2


@pytest.mark.parametrize(("point", "t_transient"), LATE_PHASE_SHIFT)
def test_phase_shift_point_late_window(point, t_transient):
    # A 60 s window late enough that the exact nominal is periodic (successive maxima
    # identical to 1e-6), the exact twin is on the same orbit (its maxima are the
    # nominal's to 1e-6) shifted in time, and the exact time-aligned D_i > 1/3.
    t_end = t_transient + 60.0
    ref, cyc = exact_phase_shift_case(point, t_transient, t_end)
    assert cyc is not None, "the exact window motion must be periodic"
    assert np.ptp(cyc["period"]) < 1e-5
    assert max(cyc["on_orbit"]) < 1e-6
    period = cyc["period"][0]
    tau_exact = mod_period(cyc["shift"][0], period)
    assert abs(mod_period(cyc["shift"][1] - cyc["shift"][0], period)) < 1e-5
    assert (ref["D"] > ALPHA).all()  # the paper's test: chaotic, from the phase shift

    ds = ss.classify_grid(
        v0=point[0],
        T01=point[1],
        T02=point[2],
        t_transient=t_transient,
        t_end=t_end,
        indicators=("twin", "orbit"),
        rtol=1e-10,
        atol=1e-10,
    )
    assert int(ds.status) == 0
    # The phase shift is acquired during the long chaotic transient. In the exact
    # solution it is well conditioned (a 1e-7 relative change of the twin's offset moves
    # it by < 1e-6 s at all three points), but at the default tolerances (1e-8) the
    # regularised solve is not converged there: at (1.3, 29.43, 20) D_1 = 0.83 or 1.22
    # depending on last-bit rounding of the Runge-Kutta stages, against 0.782 exact. At
    # 1e-9 and 1e-10 it converges (0.7827 and 0.7824-0.7827), hence the tolerances here.
    np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=0.02)
    assert ds.chaotic.values.all()
    assert not ds.orbit_chaotic.values.any()
    assert (ds.orbit_divergence.values < 0.01).all()
    # The reported shift is within 0.1 s of a shift that aligns the exact trajectories
    # (it may differ from tau_exact by a near-symmetry of the orbit: at (0.4, 5, 19.62)
    # the exact orbit is within 4e-5 A of itself shifted by half its 26.1 s period, and
    # tau = 0.67 s, against -12.38 s).
    tau = float(ds.orbit_phase_shift)
    ts = np.arange(t_transient + 6.0, t_end - 6.0, 0.01)
    best = min(
        np.max(exact_aligned_divergence(cyc, tau + dt, ts, ref["A"]))
        for dt in np.linspace(-0.1, 0.1, 21)
    )
    assert best < 0.01, (tau, tau_exact, best)
    assert (exact_aligned_divergence(cyc, tau_exact, ts, ref["A"]) < 1e-4).all()


@pytest.mark.parametrize("point", PHASE_SHIFT)
def test_phase_shift_point_paper_window(model, point):
    # In the paper's window [60, 120] s the exact twin is already on the nominal's
    # (still converging) cycle up to a phase shift: the exact time-aligned D_i > 1/3,
    # while the exact divergence after the best shift |tau| <= 6 s is below 0.02.
    ref = reference.reference_indicators(reference.Params(*point), dt_sample=1e-2)
    params = reference.Params(*point)
    nominal = reference.solve_exact(params, reference.DEFAULT_Y0, 120.0)
    y_twin = np.array(reference.DEFAULT_Y0)
    y_twin[0::2] += 0.005 * ref["A"]
    twin = reference.solve_exact(params, y_twin, 120.0)
    ts = np.arange(6001) * 0.01 + 60.0
    a = nominal.sample(ts)[:, 0::2]
    b = twin.sample(ts)[:, 0::2][600:-600]
    o_exact = min(
        (np.max(np.abs(a[k : k + b.shape[0]] - b), axis=0) / ref["A"] for k in range(1201)),
        key=np.max,
    )
    assert (ref["D"] > ALPHA).all()
    assert (o_exact < 0.02).all()

    ds = model[point]
    assert ds.chaotic.values.all()
    np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=0.05)
    assert not ds.orbit_chaotic.values.any()
    np.testing.assert_allclose(ds.orbit_divergence.values, o_exact, atol=0.01)
    # Transient chaos aside, the regular verdict agrees with the other indicators.
    assert float(ds.lyapunov) < 0.006
    assert (ds.zero_one.values < 0.15).all()


#: Points of both sections where the exact twin settles on the nominal's periodic orbit
#: shifted by more than the short search range (6 s): (point, exact shift [s]). Found by
#: scanning both sections for points where the twin test says chaotic and the Lyapunov
#: exponent is below 0.005 s-1, then checked with the exact reference (issue 15).
LONG_PHASE_SHIFT = [
    ((0.7, 44.0, 19.62), 10.62),
    ((1.1, 36.0, 19.62), 8.15),
    ((1.3, 22.0, 19.62), 6.40),
    ((1.8, 29.43, 32.0), -6.77),
]


def _exact_long_shift(point, dt=0.01):
    """Exact: the nominal's period in the window (its closest return after the first
    recurrence within 0.2 A_i, P_1) and the twin's best shifted distance over
    |tau| <= P_1 / 2, each over the whole overlap (NumPy only)."""
    params = reference.Params(*point)
    ref = reference.reference_indicators(params, dt_sample=1e-2)
    amp = ref["A"]
    nominal = reference.solve_exact(params, reference.DEFAULT_Y0, 120.0)
    y_twin = np.array(reference.DEFAULT_Y0)
    y_twin[0::2] += 0.005 * amp
    twin = reference.solve_exact(params, y_twin, 120.0)
    ts = 60.0 + dt * np.arange(round(60.0 / dt) + 1)
    a = nominal.sample(ts)[:, 0::2]
    b = twin.sample(ts)[:, 0::2]
    n = len(ts)
    r = np.array([np.max(np.abs(a[lag:] - a[:-lag]) / amp) for lag in range(1, n // 2)])
    within = (np.cumsum(r > 0.5) > 0) & (r <= 0.2)
    back = np.nonzero(within)[0]
    assert back.size, "the exact nominal does not recur in the window"
    period = (back[0] + 1) * dt  # the first lag within the tolerance bounds the search
    run = back[0] + np.argmax(np.append(~within[back[0] :], True))  # the run's end
    closest = (back[0] + np.argmin(r[back[0] : run]) + 1) * dt  # the period
    best = (np.inf, 0.0)
    for k in range(-round(period / (2 * dt)), round(period / (2 * dt)) + 1):
        x, y = (a[k:], b[: n - k]) if k >= 0 else (a[: n + k], b[-k:])
        d = np.max(np.abs(x - y) / amp)
        best = min(best, (d, k * dt))
    return ref["D"], closest, best


@pytest.mark.parametrize(("point", "shift"), LONG_PHASE_SHIFT)
def test_long_phase_shift_points(point, shift):
    """A twin on the nominal's periodic orbit shifted by more than 6 s (a third to a
    half of the period): the orbit test searches the shifts over a whole period."""
    exact_d, period, (exact_o, exact_tau) = _exact_long_shift(point)
    assert (exact_d > ALPHA).all()  # the time-aligned test says chaotic
    assert exact_o < 0.05
    assert abs(exact_tau - shift) < 0.02 and abs(exact_tau) > 6.0
    v0, t01, t02 = point
    ds = ss.classify_grid(v0=np.array([v0]), T01=t01, T02=t02, indicators=("twin", "orbit")).isel(
        v0=0
    )
    assert ds.chaotic.values.all()
    assert not ds.orbit_chaotic.values.any()
    assert (ds.orbit_divergence.values < exact_o + 0.03).all()
    np.testing.assert_allclose(float(ds.orbit_period), period, atol=0.02)
    assert abs(float(ds.orbit_phase_shift) - exact_tau) < 0.2


# --------------------------------------------------------------------------------------
# Agreement on a hand-made Dataset
# --------------------------------------------------------------------------------------


def synthetic_dataset():
    # 6 points (v0 x T01 = 3 x 2), the last one failed (status 1).
    chaotic = np.array(  # twin, per oscillator
        [[[0, 0], [1, 0]], [[0, 1], [0, 0]], [[1, 1], [0, 0]]], dtype=np.int8
    )
    orbit = np.array([[[0, 0], [0, 0]], [[0, 1], [0, 0]], [[1, 1], [1, 1]]], dtype=np.int8)
    lyap = np.array([[0.0, 0.02], [0.005, 0.03], [0.2, np.nan]])
    zero_one = np.array(
        [[[0.1, 0.2], [0.9, 0.1]], [[0.3, 0.6], [0.2, 0.1]], [[0.9, 0.95], [0.0, 0.0]]]
    )
    status = np.array([[0, 0], [0, 0], [0, 1]], dtype=np.int8)
    dims2, dims3 = ("v0", "T01"), ("v0", "T01", "oscillator")
    return xr.Dataset(
        {
            "chaotic": (dims3, chaotic),
            "orbit_chaotic": (dims3, orbit),
            "lyapunov": (dims2, lyap),
            "zero_one": (dims3, zero_one),
            "status": (dims2, status),
        },
        coords={"v0": [1.0, 2.0, 3.0], "T01": [10.0, 20.0], "oscillator": [1, 2]},
    )


def test_agreement_confusion_matrices():
    # Per point (either oscillator), points (1,10) (1,20) (2,10) (2,20) (3,10) [(3,20)
    # failed]: twin 0 1 1 0 1; lyapunov (> 0.01) 0 1 0 1 1; orbit 0 0 1 0 1;
    # zero_one (> 0.5) 0 1 1 0 1.
    agr = ss.indicator_agreement(synthetic_dataset())
    assert agr.indicators == ALL
    assert (agr.n_points, agr.n_excluded) == (5, 1)
    assert agr.chaotic == {"twin": 3, "lyapunov": 3, "orbit": 2, "zero_one": 3}
    expected = {  # [[both regular, only B], [only A, both chaotic]]
        ("twin", "lyapunov"): [[1, 1], [1, 2]],
        ("twin", "orbit"): [[2, 0], [1, 2]],
        ("twin", "zero_one"): [[2, 0], [0, 3]],
        ("lyapunov", "orbit"): [[1, 1], [2, 1]],
        ("lyapunov", "zero_one"): [[1, 1], [1, 2]],
        ("orbit", "zero_one"): [[2, 1], [0, 2]],
    }
    assert set(agr.confusion) == set(expected)
    for pair, m in expected.items():
        np.testing.assert_array_equal(agr.confusion[pair], m, err_msg=str(pair))
        assert agr.fraction_agreeing[pair] == pytest.approx(np.trace(m) / 5)
    assert agr.fraction_agreeing["twin", "zero_one"] == 1.0
    assert agr.kappa["twin", "zero_one"] == pytest.approx(1.0)
    # Cohen's kappa of [[1, 1], [1, 2]]: po = 3/5, pe = (2*2 + 3*3)/25 = 13/25.
    assert agr.kappa["twin", "lyapunov"] == pytest.approx((0.6 - 0.52) / 0.48)
    text = agr.table()
    assert "twin vs lyapunov" in text and "lyapunov > 0.01" in text
    d = agr.to_dict()
    assert d["pairs"]["twin vs orbit"]["confusion"] == [[2, 0], [1, 2]]


def test_agreement_with_the_ensemble_and_extra_dimensions():
    # The ensemble's verdict per oscillator (0 regular, 1 uncertain, 2 chaotic); either
    # oscillator: points (1,10) (1,20) (2,10) (2,20) (3,10) -> chaotic, uncertain,
    # regular, uncertain, chaotic. Its pairs leave out the two uncertain points. A
    # variable with a dimension of its own (the maxima indicator's ``maximum``) is not a
    # point dimension.
    verdict = np.array([[[2, 0], [1, 0]], [[0, 0], [0, 1]], [[2, 1], [0, 0]]], dtype=np.int8)
    ds = synthetic_dataset().assign(
        chaos_verdict=(("v0", "T01", "oscillator"), verdict),
        ensemble_status=(("v0", "T01"), np.zeros((3, 2), np.int8)),
        maxima=(("v0", "T01", "oscillator", "maximum"), np.zeros((3, 2, 2, 7))),
    )
    agr = ss.indicator_agreement(ds)
    assert agr.indicators == (*ALL, "ensemble")
    assert (agr.n_points, agr.n_excluded) == (5, 1)
    assert agr.uncertain == {"ensemble": 2}
    assert agr.chaotic["ensemble"] == 2
    # twin 0 1 1 0 1 -> on (1,10) (2,10) (3,10): 0 1 1 against ensemble 1 0 1.
    np.testing.assert_array_equal(agr.confusion["twin", "ensemble"], [[0, 1], [1, 1]])
    np.testing.assert_array_equal(agr.confusion["twin", "orbit"], [[2, 0], [1, 2]])
    assert "ensemble: 2 uncertain points" in agr.table()
    assert agr.to_dict()["uncertain"] == {"ensemble": 2}
    agr1 = ss.indicator_agreement(ds, oscillator=1)  # 2 1 0 0 2: (1,20) uncertain
    assert (agr1.uncertain, agr1.chaotic["ensemble"]) == ({"ensemble": 1}, 2)


def test_agreement_options():
    ds = synthetic_dataset()
    # Oscillator 1 only: twin 0 1 0 0 1, orbit 0 0 0 0 1.
    agr = ss.indicator_agreement(ds, oscillator=1)
    np.testing.assert_array_equal(agr.confusion["twin", "orbit"], [[3, 0], [1, 1]])
    assert agr.reduction == "oscillator 1"
    # A higher Lyapunov threshold: lyapunov 0 0 0 0 1.
    agr = ss.indicator_agreement(ds[["chaotic", "lyapunov", "status"]], lyapunov_threshold=0.1)
    assert agr.indicators == ("twin", "lyapunov")
    np.testing.assert_array_equal(agr.confusion["twin", "lyapunov"], [[2, 0], [2, 1]])
    # A failed 0-1 solve excludes its point: points (1,10) (2,10) (2,20) (3,10) remain.
    failed_01 = (ds.v0 == 1.0) & (ds.T01 == 20.0)
    bad = ds.assign(zero_one_status=xr.where(failed_01, 1, 0).astype(np.int8))
    agr = ss.indicator_agreement(bad)
    assert (agr.n_points, agr.n_excluded) == (4, 2)
    np.testing.assert_array_equal(agr.confusion["twin", "orbit"], [[2, 0], [0, 2]])
    with pytest.raises(ValueError, match="no chaos indicator"):
        ss.indicator_agreement(ds[["status"]])
    with pytest.raises(ValueError, match="zero_one_threshold"):
        ss.indicator_agreement(ds, zero_one_threshold=2.0)
    with pytest.raises(ValueError, match="oscillator"):
        ss.indicator_agreement(ds, oscillator=3)
    with pytest.raises(ValueError, match="Dataset"):
        ss.indicator_agreement(ds["chaotic"])


def test_agreement_on_model_points(model):
    ds = xr.concat([model[p] for p in (FIG7, STRONG, *REGULAR)], dim="point")
    agr = ss.indicator_agreement(ds)
    assert agr.n_points == 5
    for pair, frac in agr.fraction_agreeing.items():
        assert frac == 1.0, pair
    assert agr.chaotic == dict.fromkeys(ALL, 2)


# --------------------------------------------------------------------------------------
# Dataset contract, recompilation, defaults, option checks
# --------------------------------------------------------------------------------------

NEW_VARIABLES = {
    "lyapunov": ("s-1", False),
    "lyapunov_status": ("1", False),
    "zero_one_status": ("1", False),
    "orbit_divergence": ("1", True),
    "orbit_chaotic": ("1", True),
    "orbit_phase_shift": ("s", False),
    "zero_one": ("1", True),
}


def test_dataset_contract(model, tmp_path):
    ds = model[FIG7]
    for name, (units, per_oscillator) in NEW_VARIABLES.items():
        var = ds[name]
        assert var.attrs["units"] == units, name
        assert var.attrs["long_name"], name
        assert ("oscillator" in var.dims) == per_oscillator, name
    flag = ds.orbit_chaotic
    assert flag.dtype == np.int8
    np.testing.assert_array_equal(flag.attrs["flag_values"], [0, 1])
    assert flag.attrs["flag_meanings"] == "regular chaotic"
    for name in ("lyapunov_status", "zero_one_status"):
        assert ds[name].dtype == np.int8
        assert ds[name].attrs["flag_meanings"] == ds.status.attrs["flag_meanings"]
        np.testing.assert_array_equal(ds[name].attrs["flag_values"], np.arange(5))
    assert ds.lyapunov.dtype == np.float64
    assert ds.zero_one.attrs["valid_min"] == 0.0 and ds.zero_one.attrs["valid_max"] == 1.0
    assert ds.attrs["indicators"] == "twin,lyapunov,orbit,zero_one"
    assert ds.attrs["lyapunov_time"] == 60.0 + DEFAULT_LYAPUNOV_DURATION
    assert ds.attrs["orbit_metric"] == "shift"
    assert ds.attrs["zero_one_samples"] == 500
    path = tmp_path / "chaos.nc"
    ds.to_netcdf(path)
    back = xr.load_dataset(path)
    xr.testing.assert_identical(back[list(NEW_VARIABLES)], ds[list(NEW_VARIABLES)])
    for name in NEW_VARIABLES:
        for key, value in ds[name].attrs.items():
            np.testing.assert_array_equal(back[name].attrs[key], value)


def test_default_output_unchanged(model):
    # The default is the paper's twin test alone: no new variables or attributes, and
    # the twin outputs are the same with other indicators selected.
    point = PHASE_SHIFT[0]
    (ds,) = run_points([point]).values()
    assert set(ds.data_vars) == {
        "amplitude",
        "divergence",
        "chaotic",
        "max_stick_time",
        "stick_count",
        "stick_fraction",
        "stick_class",
        "brief_stick",
        "hyperchaotic",
        "status",
        "n_steps",
    }
    assert ds.attrs["indicators"] == "twin"
    assert not any(k.startswith(("lyapunov_", "orbit_", "zero_one_")) for k in ds.attrs)
    full = model[point]
    for name in ds.data_vars:
        np.testing.assert_allclose(ds[name].values, full[name].values, rtol=1e-12, err_msg=name)
    # And it agrees with the exact reference (amplitude to the default tolerances).
    ref = reference.reference_indicators(reference.Params(*point), dt_sample=1e-2)
    np.testing.assert_allclose(ds.amplitude.values, ref["A"], rtol=5e-4)
    np.testing.assert_array_equal(ds.chaotic.values.astype(bool), ref["chaotic"])


def test_no_recompilation_across_values(passes_traced_once):
    # The two passes of a sweep, each traced once (nominal_batch and twin_batch look
    # them up in the module at trace time).
    # Short runs; a chunk size no other test uses, so the first call traces once.
    base = {"chunk_size": 3, "T02": 19.62, "t_end": 30.0, "t_transient": 15.0}
    ss.classify_grid(
        v0=np.array([1.0, 2.0, 2.5]),
        T01=10.0,
        indicators=(
            "twin",
            ss.LyapunovExponent(time=40.0),
            "orbit",
            ss.ZeroOneTest(samples=60, sampling_step=1.0),
        ),
        **base,
    )
    ss.classify_grid(
        v0=np.array([1.5, 3.0, 0.5]),
        T01=30.0,
        alpha=0.5,
        perturbation=0.01,
        indicators=(
            "twin",
            ss.LyapunovExponent(
                time=45.0, transient=10.0, renormalisation=0.5, separation=1e-7, rtol=1e-9
            ),
            "orbit",
            ss.ZeroOneTest(samples=60, sampling_step=1.5, transient=5.0),
        ),
        **base,
    )


def test_indicator_option_checks():
    def resolve(ind):
        return resolve_indicators(ind, t_transient=60.0, t_end=120.0, dtype=np.float64)

    assert [i.name for i in resolve(("zero_one", "twin"))] == ["twin", "zero_one"]
    assert [i.name for i in resolve("lyapunov")] == ["lyapunov"]
    with pytest.raises(ValueError, match=r"unknown indicator 'twins'.*built-in ones"):
        resolve(("twin", "twins"))
    with pytest.raises(ValueError, match="more than once"):
        resolve(("twin", ss.TwinTest()))
    with pytest.raises(ValueError, match="at least one"):
        resolve(())
    with pytest.raises(ValueError, match="must exceed"):
        resolve(ss.LyapunovExponent(time=50.0))
    with pytest.raises(ValueError, match="separation"):
        resolve(ss.LyapunovExponent(separation=0.5))
    with pytest.raises(ValueError, match="renormalisation"):
        resolve(ss.LyapunovExponent(renormalisation=-1.0))
    with pytest.raises(ValueError, match="metric"):
        resolve(ss.OrbitTest(metric="time"))
    with pytest.raises(ValueError, match="max_shift"):
        resolve(ss.OrbitTest(max_shift=0.5))
    with pytest.raises(ValueError, match="samples"):
        resolve(ss.ZeroOneTest(samples=10))
    with pytest.raises(ValueError, match="indicators"):
        ss.classify_grid(v0=1.0, T01=30.0, T02=19.62, indicators=("chaos",))


@pytest.mark.slow
def test_float32_runs_all_indicators():
    ds = ss.classify_grid(
        v0=np.array([1.0, 2.5]),
        T01=30.0,
        T02=19.62,
        dtype="float32",
        indicators=(
            "twin",
            "lyapunov",
            "orbit",
            "zero_one",
        ),
    )
    # The 1000 s solve of the 0-1 test exceeds the step budget in float32 (time
    # resolution): reported in zero_one_status, the other results are kept.
    assert (ds.status == 0).all()
    assert (ds.lyapunov_status == 0).all()
    assert (ds.zero_one_status == 1).all()
    assert np.isnan(ds.zero_one.values).all()
    for name in ("lyapunov", "orbit_divergence", "orbit_phase_shift", "zero_one"):
        assert ds[name].dtype == np.float32, name
    # Fig. 7 chaotic, Fig. 9 regular, by the twin and orbit tests.
    np.testing.assert_array_equal(ds.chaotic.values.any(-1), [True, False])
    np.testing.assert_array_equal(ds.orbit_chaotic.values.any(-1), [True, False])


@pytest.mark.slow
def test_orbit_set_metric_runs():
    ds = ss.classify_grid(
        v0=np.array([1.0, 2.5]),
        T01=30.0,
        T02=19.62,
        indicators=("twin", ss.OrbitTest(metric="set")),
    )
    assert (ds.status == 0).all()
    assert np.isnan(ds.orbit_phase_shift.values).all()
    # The regular point's twin traces the same closed orbit.
    assert (ds.orbit_divergence.sel(v0=2.5).values < 0.05).all()
