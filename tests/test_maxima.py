"""The orbit-diagram maxima and periodicity (``indicators=("twin", "maxima")``).

References are analytic (a cubic's maximum, the Coulomb stick-slip cycle) or the exact
event-driven solution of ``stickslip_jax.testing`` (its located ``v_i = 0`` instants),
never the code under test."""

import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, testing as T
from stickslip_jax.indicators import MaximaIndicator, Variable, periodicity_meanings
from stickslip_jax.monitors import chronological, step_maximum

MAXIMA = ("twin", "maxima")
MAX_ORDER = MaximaIndicator().max_order
CODE = {m: k for k, m in enumerate(periodicity_meanings(MAX_ORDER))}
#: Maxima of the smoothed solve against the exact ones at the defaults.
VALUE_RTOL = 1e-4
TIME_ATOL = 2e-3


def test_step_maximum_of_cubics():
    """Exact for quadratics (the Hermite cubic reproduces them); a maximum on a step
    boundary is found in the step that ends there, not in the next; lines, minima and
    plateaus have none."""
    h = np.float64(1.0)

    def run(p0, p1, m0, m1):
        found, s = step_maximum(*(np.array([v], np.float64) for v in (p0, p1, m0, m1)), h)
        return bool(found[0]), float(s[0])

    assert run(0.0, 0.0, 1.0, -1.0) == (True, 0.5)  # x = s - s^2
    assert run(0.0, 1.0, 2.0, 0.0) == (True, 1.0)  # x = 2 s - s^2: at the end
    assert run(1.0, 0.0, 0.0, -2.0)[0] is False  # x = 1 - s^2: the same maximum, next step
    assert run(0.0, 1.0, 1.0, 1.0)[0] is False  # a line (a mass stuck on the belt)
    assert run(0.0, 0.0, -1.0, 1.0)[0] is False  # a minimum
    assert run(1.0, 1.0, 0.0, 0.0)[0] is False  # a plateau (stuck, belt at rest)

    # A true cubic, x = (s - 0.3)^2 (s - 2): maximum at s = 0.3 (minimum at 4.3 / 3 > 1).
    def x(s):
        return (s - 0.3) ** 2 * (s - 2)

    def dx(s):
        return (s - 0.3) * (3 * s - 4.3)

    found, s = run(x(0.0), x(1.0), dx(0.0), dx(1.0))
    assert found and abs(s - 0.3) < 1e-12


def test_ring_buffer_keeps_the_latest_in_time_order():
    acc = {
        "values": np.array([[3.0, 4.0, 2.0]]),
        "times": np.array([[30.0, 40.0, 20.0]]),
        "count": np.array([5], np.int32),
    }
    values, times, stored = chronological(acc)
    np.testing.assert_array_equal(values, [[2.0, 3.0, 4.0]])
    np.testing.assert_array_equal(times, [[20.0, 30.0, 40.0]])
    assert int(stored[0]) == 3


def test_options_and_variables_are_checked():
    with pytest.raises(ValueError, match="max_maxima"):
        ss.classify_grid(v0=1.0, indicators=MaximaIndicator(max_maxima=8, max_order=4))
    with pytest.raises(ValueError, match="tolerance"):
        ss.classify_grid(v0=1.0, indicators=MaximaIndicator(tolerance=-1.0))
    with pytest.raises(ValueError, match="integer"):
        ss.classify_grid(v0=1.0, indicators=MaximaIndicator(max_maxima=8.0))
    with pytest.raises(ValueError, match="trailing"):
        Variable("x", {"long_name": "x", "units": "1"}, True, trailing=("oscillator", 3))
    with pytest.raises(ValueError, match="trailing"):
        Variable("x", {"long_name": "x", "units": "1"}, True, trailing=("k", 0))


def _exact_maxima(sol, n, t_lo=60.0, t_hi=120.0):
    out = []
    for i in range(n):
        lo, hi = sol.extrema(i, t_lo, t_hi)
        times, values = T.exact_maxima(sol, i, t_lo, t_hi)
        out.append((times, values, 0.5 * (hi - lo)))
    return out


def _check_against_exact(ds, sol, n, *, compare_values=True):
    """Our maxima, their number and the period test against the exact solution."""
    for i, (times, values, amp) in enumerate(_exact_maxima(sol, n)):
        ours = ds.isel(oscillator=i)
        k = int(ours.n_maxima)
        assert int(ours.maxima_overflow) == 0
        order, period = T.sequence_period(times, values, amp)
        assert int(ours.period_order) == order, (i, order)
        if not compare_values:
            continue
        assert k == len(values), (i, k, len(values))
        got = ours.maxima.values[:k]
        np.testing.assert_allclose(ours.maxima_time.values[:k], times, atol=TIME_ATOL, rtol=0)
        # Relative to the value (or to A_i, for a maximum near x = 0).
        scale = np.maximum(np.abs(values), amp)
        assert np.all(np.abs(got - values) <= VALUE_RTOL * scale), np.max(
            np.abs(got - values) / scale
        )
        assert np.all(np.isnan(ours.maxima.values[k:]))
        if order:
            np.testing.assert_allclose(float(ours.period), period, rtol=VALUE_RTOL)
        else:
            assert np.isnan(float(ours.period))


def _point(system=None, **values):
    kw = {k: np.array([v]) for k, v in values.items() if k not in ("y0", "t_end", "t_transient")}
    kw.update({k: v for k, v in values.items() if k in ("y0", "t_end", "t_transient")})
    ds = ss.classify_grid(system, chunk_size=1, indicators=MAXIMA, **kw)
    return ds.squeeze([d for d in ds.dims if d not in ("oscillator", "maximum")])


def test_coulomb_single_mass_one_maximum_per_period():
    """The analytic stick-slip cycle: one maximum per period at ``x_max``, period order
    1, the analytic period, at three belt speeds."""
    m, k, fs, fk = 1.5, 2.0, 1.0, 0.4
    system = models.SingleMassBelt(m=m, k=k, friction=models.Coulomb(static=fs, kinetic=fk))
    for v0 in (0.1, 0.3, 0.8):
        cycle = T.coulomb_limit_cycle(m, k, fs, fk, v0)
        ds = _point(system, v0=v0, y0=(0.0, v0), t_end=240.0, t_transient=120.0)
        assert int(ds.status) == 0
        ds = ds.isel(oscillator=0)
        n = int(ds.n_maxima)
        assert abs(n - 120.0 / cycle["period"]) <= 1
        np.testing.assert_allclose(ds.maxima.values[:n], cycle["x_max"], rtol=1e-4)
        assert int(ds.period_order) == 1
        np.testing.assert_allclose(float(ds.period), cycle["period"], rtol=1e-4)
        assert int(ds.periodicity) == CODE["period_1"]
        np.testing.assert_allclose(np.diff(ds.maxima_time.values[:n]), cycle["period"], 1e-4)


@pytest.fixture(scope="module")
def paper(paper_points):
    """Ours and the exact solution at the named points used here and the period-n point."""
    points = {k: paper_points[k] for k in ("fig9", "fig10", "fig11a", "fig7", "fig11b")}
    points["period_n"] = PERIOD_N
    return {
        name: (_point(v0=p[0], T01=p[1], T02=p[2]), T.solve_exact(T.Params(*p), t_end=120.0))
        for name, p in points.items()
    }


#: A period-n window found with the exact reference on the line T01 = 30, T02 = 19.62
#: (the line through Figures 7 and 9): at v0 = 1.1 mass 1 has 4 distinct maxima per
#: period, mass 2 has 3, with the common period 17.34 s.
PERIOD_N = (1.1, 30.0, 19.62)


#: What the exact reference shows at the regular named points: Figure 9 a period-1
#: stick-slip cycle; Figure 10 a cycle still settling in the window (its maxima drift by
#: more than 1e-3 A_i up to t = 120: aperiodic, and regular by the twin test); Figure
#: 11a mass 1 with 3 distinct maxima per period, mass 2 with one.
REGULAR = {"fig9": (1, 1), "fig10": (0, 0), "fig11a": (3, 1)}


@pytest.mark.parametrize("name", sorted(REGULAR))
def test_regular_named_points_match_the_exact_maxima(paper, name):
    ds, sol = paper[name]
    _check_against_exact(ds, sol, 2)
    orders = REGULAR[name]
    assert ds.period_order.values.tolist() == list(orders)
    want = [CODE[f"period_{p}"] if p else CODE["aperiodic_regular"] for p in orders]
    assert ds.periodicity.values.tolist() == want


#: Aperiodic named points: Figure 7 chaotic; Figure 11b a slow transient, regular by
#: the twin test (exact D = 0.315, 0.133 < 1/3; see the README's named points).
APERIODIC = {"fig7": "chaotic", "fig11b": "aperiodic_regular"}


@pytest.mark.parametrize("name", sorted(APERIODIC))
def test_chaotic_named_points_are_aperiodic(paper, name):
    ds, sol = paper[name]
    _check_against_exact(ds, sol, 2, compare_values=False)
    assert ds.period_order.values.tolist() == [0, 0]
    assert ds.periodicity.values.tolist() == [CODE[APERIODIC[name]]] * 2
    assert np.all(np.isnan(ds.period.values))


def test_period_n_window(paper):
    ds, sol = paper["period_n"]
    _check_against_exact(ds, sol, 2)
    assert ds.period_order.values.tolist() == [4, 3]
    assert ds.periodicity.values.tolist() == [CODE["period_4"], CODE["period_3"]]
    np.testing.assert_allclose(ds.period.values, 17.338, rtol=1e-3)
