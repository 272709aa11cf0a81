"""The orbit-diagram maxima and periodicity (``indicators=("twin", "maxima")``).

References are analytic (a cubic's maximum, the Coulomb stick-slip cycle) or the exact
event-driven solution of ``stickslip_jax.testing`` (its located ``v_i = 0`` instants and,
on a belt at rest, its stick intervals), never the code under test."""

from typing import ClassVar

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, testing as T
from stickslip_jax.indicators import (
    DEFAULT_MAXIMA_TOLERANCE,
    MaximaIndicator,
    Variable,
    periodicity_meanings,
    status_variable,
)
from stickslip_jax.monitors import chronological, step_maximum
from stickslip_jax.numerics import AbstractMonitor

MAXIMA = ("twin", "maxima")
MAX_ORDER = MaximaIndicator().max_order
TOLERANCE = DEFAULT_MAXIMA_TOLERANCE["float64"]
CODE = {m: k for k, m in enumerate(periodicity_meanings(MAX_ORDER))}
#: Maxima of the smoothed solve against the exact ones, relative to the value (or to
#: A_i): at the default solver tolerances (rtol = atol = 1e-8; measured at most 2.1e-4,
#: at v0 = 2.6 on the line T01 = 30, T02 = 19.62), and at rtol = atol = 1e-10 (measured
#: 4.3e-7 there).
DEFAULT_RTOL = 3e-4
VALUE_RTOL = 1e-4
TIGHT = {"rtol": 1e-10, "atol": 1e-10}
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


def test_a_plateau_has_no_maximum_when_compiled():
    """A mass at rest (``m0 = m1 = 0``, ``p0 = p1``) under ``jit``, as in the solver: XLA
    fused ``6 p0 - 6 p1`` into an FMA whose rounding gave the cubic a slope of an ulp,
    and a maximum at ``s = 1`` (2 of these 4 positions in float64)."""
    for dtype in (np.float64, np.float32):
        p = np.array([0.027647597064042594, 0.03085531, 0.1, 0.3, -0.7, 12.345], dtype)
        z = np.zeros_like(p)
        for h in (1e-3, 0.37, 60.0):
            found, _ = jax.jit(step_maximum)(p, p, z, z, dtype(h))
            assert not np.asarray(found).any(), (dtype, h)


def test_belt_at_rest_has_no_maxima():
    """``v0 = 0``: both masses of the paper's system stick at rest from t = 0.07 and 0.08 s
    on (exact solution: no maximum in the window); they got one spurious maximum (mass
    1, at t = 120 s) and ``aperiodic_regular`` instead of ``no_maxima``."""
    system = models.TwoMassBelt(v0=0.0, T01=30.0, T02=19.62)
    sol = T.solve_exact(system, None, 120.0)
    assert all(T.exact_maxima(sol, i, 60.0, 120.0)[0].size == 0 for i in range(2))
    ds = ss.classify_grid(system, v0=np.array([0.0]), indicators=("twin", "maxima"))
    np.testing.assert_array_equal(ds.n_maxima.values, [[0, 0]])
    np.testing.assert_array_equal(ds.periodicity.values, [[0, 0]])  # no_maxima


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


def test_status_variable_is_a_status_flag():
    # What an indicator with a solve of its own declares for its status (a flag per
    # point with the meanings of the point's status, never masked).
    var = status_variable("mine_status", "solver status of my solve")
    assert (var.name, var.kind, var.per_oscillator) == ("mine_status", "status", False)
    assert var.attrs["long_name"] == "solver status of my solve" and var.attrs["units"] == "1"
    assert var.attrs["flag_meanings"].split() == list(ss.STATUS_MEANINGS)
    np.testing.assert_array_equal(var.attrs["flag_values"], np.arange(len(ss.STATUS_MEANINGS)))


def _exact_maxima(sol, n, t_lo=60.0, t_hi=120.0):
    out = []
    for i in range(n):
        lo, hi = sol.extrema(i, t_lo, t_hi)
        times, values = T.exact_maxima(sol, i, t_lo, t_hi)
        out.append((times, values, 0.5 * (hi - lo)))
    return out


def _check_against_exact(ds, sol, n, *, compare_values=True, rtol=DEFAULT_RTOL):
    """Our maxima, their number and the period test against the exact solution."""
    for i, (times, values, amp) in enumerate(_exact_maxima(sol, n)):
        ours = ds.isel(oscillator=i)
        k = int(ours.n_maxima)
        assert int(ours.maxima_overflow) == 0
        order, period = T.sequence_period(times, values, amp, tolerance=TOLERANCE)
        assert int(ours.period_order) == order, (i, order)
        if not compare_values:
            continue
        assert k == len(values), (i, k, len(values))
        got = ours.maxima.values[:k]
        np.testing.assert_allclose(ours.maxima_time.values[:k], times, atol=TIME_ATOL, rtol=0)
        # Relative to the value (or to A_i, for a maximum near x = 0).
        scale = np.maximum(np.abs(values), amp)
        assert np.all(np.abs(got - values) <= rtol * scale), np.max(np.abs(got - values) / scale)
        assert np.all(np.isnan(ours.maxima.values[k:]))
        if order:
            np.testing.assert_allclose(float(ours.period), period, rtol=1e-4)
        else:
            assert np.isnan(float(ours.period))


OPTIONS = ("y0", "t_end", "t_transient", "rtol", "atol")


def _point(system=None, **values):
    kw = {k: np.array([v]) for k, v in values.items() if k not in OPTIONS}
    kw.update({k: v for k, v in values.items() if k in OPTIONS})
    ds = ss.classify_grid(system, indicators=MAXIMA, **kw)
    return ds.squeeze([d for d in ds.dims if d not in ("oscillator", "maximum")])


def test_coulomb_single_mass_one_maximum_per_period():
    """The analytic stick-slip cycle: one maximum per period at ``x_max``, period order
    1, the analytic period, at two belt speeds."""
    m, k, fs, fk = 1.5, 2.0, 1.0, 0.4
    system = models.SingleMassBelt(m=m, k=k, friction=models.Coulomb(static=fs, kinetic=fk))
    for v0 in (0.1, 0.8):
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
    points["doubled"] = DOUBLED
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


#: A period doubling on the same line, found with the exact reference (v0 = 0.1 .. 4.0 in
#: steps of 0.1): period 1 at v0 = 2.5 (Figure 9, 2.663 s), period 2 from v0 = 2.6
#: (5.287 s) to 3.3, period 1 again at 3.4.
DOUBLED = (2.6, 30.0, 19.62)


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


@pytest.mark.parametrize("name", ["fig9", "fig11a", "doubled"])
def test_maxima_converge_to_the_exact_ones(paper, name):
    """At rtol = atol = 1e-10 the maxima are within 1e-4 (relative) of the exact ones."""
    _, sol = paper[name]
    v0, t01, t02 = {"fig9": (2.5, 30.0, 19.62), "fig11a": (1.4, 29.43, 40.0)}.get(name, DOUBLED)
    ds = _point(v0=v0, T01=t01, T02=t02, **TIGHT)
    _check_against_exact(ds, sol, 2, rtol=VALUE_RTOL)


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


def test_period_doubling(paper):
    single, _ = paper["fig9"]
    ds, sol = paper["doubled"]
    _check_against_exact(ds, sol, 2)
    assert ds.period_order.values.tolist() == [2, 2]
    assert ds.periodicity.values.tolist() == [CODE["period_2"]] * 2
    # Two distinct maxima per period, and about twice the return time of period 1.
    for i in range(2):
        k = int(ds.n_maxima[i])
        m = ds.maxima.values[i, :k]
        assert abs(m[0] - m[1]) > 1e-2 * float(ds.amplitude[i])
    np.testing.assert_allclose(ds.period.values, 2 * single.period.values, rtol=0.02)


@pytest.mark.slow
def test_spring_block_chain_against_the_exact_solution():
    """Three blocks (velocity-weakening friction): a chaotic and a periodic belt
    speed, every block's maxima and period order against the exact solution."""
    law = models.InverseVelocity(static=1.0, delta=1.0)
    chain = models.SpringBlockChain(3, friction=law)
    speeds = (0.2, 1.2)
    ds = ss.classify_grid(chain, v0=np.array(speeds), indicators=MAXIMA)
    assert (ds.status == 0).all() and ds.sizes["oscillator"] == 3
    for v0 in speeds:
        sol = T.solve_exact(models.with_parameters(chain, {"v0": v0}), t_end=120.0)
        ours = ds.sel(v0=v0)
        regular = not ours.chaotic.values.any()
        _check_against_exact(ours, sol, 3, compare_values=regular)
        if not regular:
            assert (ours.period_order == 0).all()
            assert (ours.periodicity == CODE["chaotic"]).all()
        else:
            assert (ours.period_order > 0).all()


def test_store_resume_point_order_and_overflow(tmp_path):
    """Through a store (one chunk deleted and recomputed) and in reversed point order the
    maxima are the same, bit for bit; a buffer smaller than the number of maxima keeps
    the latest ones and counts the others (never silently). In another chunk size:
    ``test_batch.py::test_every_indicator_is_independent_of_the_chunk_size`` (slow)."""
    small = MaximaIndicator(max_maxima=6, max_order=2)
    kw = {"T01": [10.0, 30.0], "T02": 19.62, "t_end": 30.0, "t_transient": 10.0}
    kw["indicators"] = ("twin", small)
    v0 = [1.0, 2.5, 2.6, 3.5]
    ref = ss.classify_grid(v0=v0, chunk_size=2, **kw)
    assert ref.maxima.dims == ("v0", "T01", "oscillator", "maximum")
    assert ref.maxima.sizes["maximum"] == 6
    assert ref.maxima.attrs["units"] == "m" and "long_name" in ref.maxima.attrs
    assert ref.periodicity.attrs["flag_meanings"].split()[-2:] == ["aperiodic_regular", "chaotic"]
    assert (ref.n_maxima > 0).all()
    path = tmp_path / "s"
    ss.classify_grid(v0=v0, chunk_size=2, store=path, **kw)
    (path / "chunk-000001.nc").unlink()
    resumed = ss.classify_grid(v0=v0, chunk_size=2, store=path, **kw)
    combined = ss.combine_store(path)
    backwards = ss.classify_grid(v0=v0[::-1], chunk_size=2, **kw).sortby("v0")
    for ds in (resumed, combined, backwards):
        for name in ("maxima", "maxima_time", "n_maxima", "maxima_overflow", "periodicity"):
            assert ds[name].dims == ref[name].dims, name
            np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)
    # The overflow against the exact solution (20 s window: more than 6 maxima).
    ours = ref.sel(v0=2.5, T01=30.0)
    sol = T.solve_exact(T.Params(2.5, 30.0, 19.62), t_end=30.0)
    for i, (times, values, _) in enumerate(_exact_maxima(sol, 2, 10.0, 30.0)):
        assert len(values) > 6
        assert int(ours.n_maxima[i]) == len(values)
        assert int(ours.maxima_overflow[i]) == len(values) - 6
        np.testing.assert_allclose(ours.maxima_time.values[i], times[-6:], atol=TIME_ATOL)
        np.testing.assert_allclose(ours.maxima.values[i], values[-6:], rtol=DEFAULT_RTOL)


@pytest.mark.slow
def test_fine_v0_line_against_the_exact_solution():
    """The line T01 = 30, T02 = 19.62 (through Figures 7 and 9), v0 = 0.1 .. 4.0 in steps
    of 0.05: period orders equal to the exact ones everywhere, maxima and periods of the
    periodic points within the defaults' accuracy. Prints the figures of the README
    (and the points where the twin test says chaotic but the maxima repeat: a twin
    settled on the same cycle with a phase shift)."""
    v0 = np.round(np.arange(0.1, 4.0001, 0.05), 10)
    ds = ss.classify_grid(v0=v0, T01=30.0, T02=19.62, indicators=MAXIMA).squeeze()
    worst, worst_period, orders, periodic_twin_chaotic = 0.0, 0.0, {}, []
    for v in v0:
        ours = ds.sel(v0=v)
        sol = T.solve_exact(T.Params(float(v), 30.0, 19.62), t_end=120.0)
        for i, (times, values, amp) in enumerate(_exact_maxima(sol, 2)):
            o = ours.isel(oscillator=i)
            order, period = T.sequence_period(times, values, amp, tolerance=TOLERANCE)
            assert int(o.period_order) == order, (v, i, int(o.period_order), order)
            orders[order] = orders.get(order, 0) + 1
            if bool(o.chaotic) and order:
                periodic_twin_chaotic.append((float(v), i + 1, order))
            if order:
                k = int(o.n_maxima)
                assert k == len(values), (v, i)
                err = np.max(np.abs(o.maxima.values[:k] - values) / np.maximum(abs(values), amp))
                worst = max(worst, float(err))
                worst_period = max(worst_period, abs(float(o.period) / period - 1))
    print(f"\nline: {len(v0)} points, orders {sorted(orders.items())}, max relative error of a")
    print(f"maximum {worst:.2e}, of a period {worst_period:.2e}; periodic maxima where the twin")
    print(f"test says chaotic (v0, oscillator, order): {periodic_twin_chaotic}")
    chaotic = ds.chaotic.values.astype(bool)
    print(f"twin-chaotic oscillator-points {int(chaotic.sum())}, of which aperiodic ")
    print(f"{int((chaotic & (ds.period_order.values == 0)).sum())}")
    assert worst <= DEFAULT_RTOL and worst_period <= 1e-4


class _CountSteps(AbstractMonitor):
    def init(self, t0, y0, args):
        return {"steps": jnp.zeros((), jnp.int32)}

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        return {"steps": acc["steps"] + (t0 >= args.t_window).astype(jnp.int32)}

    def adjust_state(self, acc, t0, t1, y1, args):
        return acc, y1


class _StepsInWindow(ss.AbstractMonitoringIndicator):
    """A user's monitoring indicator: the accepted nominal steps inside the window."""

    name: ClassVar[str] = "steps_in_window"
    uses_twin: ClassVar[bool] = False

    def resolve(self, *, t_transient, t_end, dtype):
        return self

    def config(self):
        return {}

    def variables(self):
        attrs = {"long_name": "accepted nominal steps in the window", "units": "1"}
        return (Variable("steps_in_window", attrs, per_oscillator=False, kind="count"),)

    def twin_times(self, protocol):
        return None

    def nominal_monitor(self):
        return _CountSteps()

    def compute(self, point):
        return {"steps_in_window": point.monitors[self.name]["steps"]}


def test_a_users_monitoring_indicator():
    """The hook is general: a user's indicator folds its own monitor into the nominal
    solve and reads its accumulator; the other variables are unchanged, bit for bit."""
    kw = {"v0": np.array([1.0, 2.5]), "T01": 30.0, "T02": 19.62, "t_end": 20.0}
    kw["t_transient"] = 10.0
    ds = ss.classify_grid(indicators=("twin", _StepsInWindow()), **kw)
    plain = ss.classify_grid(**kw)
    steps = ds.steps_in_window.values
    assert ds.steps_in_window.dtype == np.int32
    assert np.all(steps > 0) and np.all(steps < ds.n_steps.values)
    for name in plain.data_vars:
        np.testing.assert_array_equal(ds[name].values, plain[name].values, err_msg=name)


def test_stops_at_the_top_of_forced_swings_are_maxima():
    """A forced mass on a belt at rest (Den Hartog's oscillator with stops): at the end
    of each swing it stops and sticks, then slides back; at the top that is a maximum
    held for a while, at the stuck position (the exact reference: a stick entered moving
    forward and left moving backwards). Without it the orbit diagram of such a mass was
    empty (``no_maxima``); before that, the step into stick ended with the slope snapped
    to 0 and stops were counted by rounding."""
    law = models.Coulomb(static=0.6, kinetic=0.5)
    system = models.SingleMassBelt(v0=0.0, friction=law, forces=models.HarmonicForcing())
    grid = {"F": np.array([1.0, 2.0]), "Omega": 0.5}
    ds = ss.classify_grid(system, indicators=MAXIMA, t_end=60.0, t_transient=20.0, **grid)
    assert (ds.status == 0).all()
    for f in grid["F"]:
        forced = models.with_parameters(system, {"F": f, "Omega": 0.5})
        sol = T.solve_exact(forced, None, 60.0)
        # The stops in the window, by the side of the swing (it swings about x = 0):
        # at F = 1 at both ends, at F = 2 at the top only.
        tops, bottoms = 0, 0
        for a, b in sol.stick_intervals[0]:
            if 20.0 <= a and b < 60.0:
                tops += sol.sample([a])[0, 0] > 0
                bottoms += sol.sample([a])[0, 0] < 0
        assert tops >= 3 and (bottoms >= 2 or f == 2.0)
        times, values = T.exact_maxima(sol, 0, 20.0, 60.0)
        assert times.size == tops  # no smooth top: every maximum is a stop
        ours = ds.sel(F=f).isel(oscillator=0)
        k = int(ours.n_maxima)
        assert k == times.size, (f, k)
        np.testing.assert_allclose(ours.maxima.values[:k], values, rtol=VALUE_RTOL)
        np.testing.assert_allclose(ours.maxima_time.values[:k], times, atol=TIME_ATOL)
        order, period = T.sequence_period(times, values, float(ours.amplitude), tolerance=TOLERANCE)
        assert int(ours.period_order) == order
        if order:
            np.testing.assert_allclose(float(ours.period), period, atol=TIME_ATOL)
    # At F = 1 the stops repeat with the forcing (period 4 pi s; the exact stops still
    # drift toward it, 12.561 and 12.565 s apart), at F = 2 not yet.
    one = ds.sel(F=1.0).isel(oscillator=0)
    assert int(one.periodicity) == CODE["period_1"]
    np.testing.assert_allclose(float(one.period), 4 * np.pi, rtol=1e-3)
    assert int(ds.sel(F=2.0).isel(oscillator=0).periodicity) == CODE["aperiodic_regular"]
