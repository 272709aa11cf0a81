"""Batching: vmapped equals one-by-one, no recompilation, float32, failure isolation."""

import jax
import numpy as np
import pytest
import xarray as xr

import stickslip_jax as ss

V0 = np.array([1.0, 2.5])
T01 = np.array([0.5, 30.0])
FLOATS = ("amplitude", "divergence", "max_stick_time", "stick_fraction")
INTS = ("chaotic", "stick_count", "stick_class", "brief_stick", "hyperchaotic", "status")


def test_batched_equals_one_by_one():
    # Bit for bit: a point's result does not depend on its batch (the default 8 lanes
    # against 3; an even and an odd lane count compile to different vector code on the CPU).
    grid = ss.classify_grid(v0=V0, T01=T01, T02=19.62)
    for v0 in V0:
        for t01 in T01:
            one = ss.classify_grid(v0=v0, T01=t01, T02=19.62, chunk_size=3)
            point = grid.sel(v0=v0, T01=t01)
            for name in FLOATS + INTS + ("n_steps",):
                np.testing.assert_array_equal(one[name].values, point[name].values)


def test_chunking_does_not_change_results():
    a = ss.classify_grid(v0=V0, T01=T01, T02=19.62)  # the default chunk, 8
    b = ss.classify_grid(v0=V0, T01=T01, T02=19.62, chunk_size=3)  # padded last chunk
    for name in FLOATS + INTS + ("n_steps",):
        np.testing.assert_array_equal(a[name].values, b[name].values)


def test_no_recompilation_across_values(passes_traced_once):
    # The two passes of a sweep, each traced at most once (nominal_batch and twin_batch
    # look them up in the module at trace time) for three sweeps of 6 points in chunks
    # of 6 with other parameter values, another swept parameter, other protocol numbers,
    # tolerances, band and escape radius: all traced. (A chunk size no other test uses,
    # so that run alone each pass is traced exactly once here.)
    kwargs = {"chunk_size": 6, "T02": 19.62}
    ss.classify_grid(v0=np.array([1.0, 2.0]), T01=np.array([10.0, 20.0, 25.0]), **kwargs)
    ss.classify_grid(v0=np.array([1.5, 3.0, 3.5]), T01=np.array([5.0, 40.0]), **kwargs)
    ss.classify_grid(
        v0=np.array([1.5]),
        T01=30.0,
        alpha=0.5,
        delta=0.2,
        rtol=1e-7,
        atol=1e-9,
        t_end=80.0,
        t_transient=30.0,
        perturbation=0.01,
        y0=(0.1, 0.0, 0.0, 0.0),
        m1=3.0,
        k2=np.array([5.0, 6.0, 6.5, 7.0, 7.5, 8.0]),
        regularisation=2e-5,
        escape_radius=1e5,
        **kwargs,
    )


def test_grids_of_similar_sizes_share_the_compiled_sweep(passes_traced_once):
    # The default chunk is a device's share of the points rounded up to a power of two,
    # and at least MIN_CHUNK_POINTS (8), so a single point and grids whose shares are 3
    # and 8 points trace (and compile) each pass at most once; without the rounding or
    # the minimum each would compile its own programs. A queue's length follows its
    # lanes alone, so 3 chunks of 8 per device (24 points) use the same programs; an
    # explicit chunk of 8 is 8 lanes for a grid of 2 points too.
    d = len(jax.local_devices())
    kw = {"T01": 30.0, "T02": 19.62, "t_end": 20.0, "t_transient": 10.0}
    assert ss.sweep.MIN_CHUNK_POINTS == 8
    for n, chunk in ((1, None), (3 * d, None), (2, 8), (8 * d, None), (24 * d, 8)):
        ds = ss.classify_grid(v0=np.linspace(0.5, 3.0, n), **kw, chunk_size=chunk)
        assert ds.attrs["chunk_size"] == 8
        assert (ds.status.values == 0).all()
    for share, chunk in ((9, 16), (17, 32), (24, 32), (33, 64)):
        assert ss.sweep.chunk_size_for(share * d, None, 2**30) == chunk
    # The memory budget and the cap still win over the minimum.
    assert ss.sweep.chunk_size_for(d, None, 3 * ss.sweep.BYTES_PER_POINT) == 3
    assert ss.sweep.chunk_size_for(d, None, 2**30, max_points=2) == 2
    # An explicit chunk: at most the points of the grid or MIN_CHUNK_POINTS.
    assert [ss.sweep.chunk_size_for(n, 4, 1.0) for n in (1, 3, 10)] == [4, 4, 4]
    assert [ss.sweep.chunk_size_for(n, 64, 1.0) for n in (2, 20, 100)] == [8, 20, 64]


def test_queue_length_follows_the_lanes_on_cpu_and_the_group_elsewhere(monkeypatch):
    # CPU devices: lanes x 16 for any group up to 16 chunks per device (one compiled
    # queue per lane count); an accelerator: the chunks needed, rounded up to a power
    # of two, so that a queue of a large default chunk stays small.
    sweep = ss.sweep.Sweep(ss.sweep.CLASSIFY_QUEUED, (), 64, np.dtype("float64"))
    d = sweep.runners[0].n_devices
    groups = (10, 100 * d, 1000 * d, 1024 * d)
    assert [sweep.queue_points(n) for n in groups] == [64 * 16] * 4

    class Accelerator:
        platform = "gpu"

    class Runner:
        n_devices, devices = 2, (Accelerator(), Accelerator())

    monkeypatch.setattr(ss.sweep.Sweep, "runners", property(lambda self: (Runner(),)))
    assert [sweep.queue_points(n) for n in (10, 200, 1000, 2048)] == [64, 128, 512, 1024]


def test_float32_agrees_with_float64():
    f64 = ss.classify_grid(v0=V0, T01=T01, T02=19.62)
    f32 = ss.classify_grid(v0=V0, T01=T01, T02=19.62, dtype="float32")
    assert f32.amplitude.dtype == np.float32
    assert (f32.status == 0).all()
    regular = (f64.chaotic == 0).all("oscillator")
    assert int(regular.sum()) >= 2
    np.testing.assert_array_equal(f32.chaotic.values, f64.chaotic.values)
    reg32 = f32.where(regular, drop=True)
    reg64 = f64.where(regular, drop=True)
    # The README: within 0.3 % and 0.004 s (measured 0.29 % and 0.0033 s).
    np.testing.assert_allclose(reg32.amplitude.values, reg64.amplitude.values, rtol=4e-3)
    np.testing.assert_allclose(reg32.max_stick_time.values, reg64.max_stick_time.values, atol=0.005)
    np.testing.assert_array_equal(reg32.stick_class.values, reg64.stick_class.values)


def test_failed_point_does_not_stop_the_sweep():
    # The frictionless point (T01 = T02 = 0) is linear and needs few steps; the others
    # stick and slip and need thousands: a small step budget fails only those.
    grid = {"v0": 2.5, "T01": np.array([0.0, 30.0]), "T02": np.array([0.0, 19.62])}
    full = ss.classify_grid(**grid)
    ds = ss.classify_grid(**grid, max_steps=2000)
    failed = ds.status == 1
    ok = ds.status == 0
    assert bool(ok.sel(T01=0.0, T02=0.0))
    assert int(failed.sum()) == 3
    for name in FLOATS:
        np.testing.assert_allclose(
            ds[name].where(ok).values, full[name].where(ok).values, rtol=1e-10
        )
        assert np.isnan(ds[name].values[failed.values]).all()
    assert (ds.chaotic.values[failed.values] == 0).all()


def test_escape_is_reported():
    ds = ss.classify_grid(v0=V0, T01=30.0, T02=19.62, escape_radius=3.0)
    assert set(np.unique(ds.status.values)) <= {0, 3}
    assert (ds.status == 3).any()


@pytest.mark.parametrize(
    "solver_name", ["Dopri5", pytest.param("Dopri8", marks=pytest.mark.slow)]
)  # each solver compiles its own sweep
def test_other_solvers_agree(solver_name):
    import diffrax

    solver = getattr(diffrax, solver_name)()
    ref = ss.classify_grid(v0=2.5, T01=np.array([0.5, 30.0]), T02=19.62)
    ds = ss.classify_grid(v0=2.5, T01=np.array([0.5, 30.0]), T02=19.62, solver=solver)
    assert ds.attrs["solver"] == solver_name
    np.testing.assert_array_equal(ds.chaotic.values, ref.chaotic.values)
    # Default tolerances give amplitudes within ~2e-4 of the exact solution (README).
    np.testing.assert_allclose(ds.amplitude.values, ref.amplitude.values, rtol=5e-4)
    xr.testing.assert_equal(ds.stick_class, ref.stick_class)


def test_progress_counts_both_passes(monkeypatch):
    # Two passes report their chunks as they finish (the first pass a share of its
    # points), and the reports add up to the points of the grid.
    import stickslip_jax.api._classify as classify_module
    from stickslip_jax.sweep import Progress

    bars = []

    class Recorder(Progress):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.calls = []
            bars.append(self)

        def __call__(self, n, total=None):
            self.calls.append(n)
            super().__call__(n, total)

    monkeypatch.setattr(classify_module, "Progress", Recorder)
    with jax.default_device(jax.devices()[0]):  # one device: chunks finish in order
        ss.classify_grid(
            v0=np.array([1.0, 1.5, 2.0]),
            T01=np.array([10.0, 30.0]),
            T02=19.62,
            t_end=20.0,
            t_transient=10.0,
            chunk_size=5,
        )
    (bar,) = bars
    assert sum(bar.calls) == 6
    # Chunks of 5 and 1: the first pass counts int(0.4 * 5) = 2 points, the second the
    # remaining 4 when its last chunk is done.
    assert bar.calls == [2, 4]


def _chunked(indicators, chunk_size):
    chain = ss.models.SpringBlockChain(3, friction=ss.models.InverseVelocity(static=1.0))
    return ss.classify_grid(
        chain,
        v0=np.array([0.2, 0.3, 0.5, 0.7, 0.9]),
        protocol=ss.Protocol(t_end=40.0, t_transient=20.0),
        indicators=indicators,
        execution=ss.Execution(chunk_size=chunk_size),
    )


@pytest.mark.slow
def test_every_indicator_is_independent_of_the_chunk_size():
    indicators = ("twin", ss.ZeroOneTest(samples=100), "maxima", "orbit", "lyapunov")
    one, three = _chunked(indicators, 1), _chunked(indicators, 3)
    assert set(one.data_vars) >= {"zero_one", "orbit_divergence", "lyapunov", "period"}
    for name in one.data_vars:
        np.testing.assert_array_equal(one[name].values, three[name].values, err_msg=name)
