"""All local devices: the queue of solves as one program over two (forced) CPU devices,
and (slow) chunks shared between them, give the results of one device, bit for bit.
Multi-device runs happen in a subprocess with
``XLA_FLAGS=--xla_force_host_platform_device_count=2``, which compares them with the same
calls on one of its devices (``jax.default_device``)."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import jax
import pytest

from stickslip_jax.sweep import batch_runner, chunk_size_for, nominal_batch, sharded_call

ROOT = Path(__file__).resolve().parents[1]

# 8 points in the default chunks (8 lanes: 4 points per device on two devices, 8 on
# one); the slow part's chunk loop in chunks of 3 (the last one 2, padded to 3), shared
# between the devices.
KW = {
    "v0": [1.0, 2.5, 3.0, 3.5],
    "T01": [10.0, 30.0],
    "T02": 19.62,
    "t_end": 20.0,
    "t_transient": 10.0,
    # The twin ensemble (``ss.EnsembleTest(n_twins=...)``, see ``_ensemble``): its
    # directions come from its seed alone, the same on any device.
    "n_twins": 4,
}
SIM = {"v0": [1.0, 2.0, 3.0], "T01": 30.0, "T02": 19.62, "t_end": 4.0, "dt_save": 0.5}

SCRIPT = textwrap.dedent(
    """
    import json, sys
    import jax, numpy as np
    jax.config.update("jax_numpy_dtype_promotion", "strict")
    jax.config.update("jax_numpy_rank_promotion", "raise")
    import stickslip_jax as ss
    from stickslip_jax import models
    from stickslip_jax.indicators import resolve_indicators
    from stickslip_jax.numerics import Numerics, Protocol, resolve_numerics, resolve_protocol
    from stickslip_jax.sweep import (
        CLASSIFY, CLASSIFY_QUEUED, Sweep, batch_runner, chunk_size_for, make_grid,
        nominal_batch, run_chunks, sharded_call, template_of)

    kw, sim, store = json.loads(sys.argv[1]), json.loads(sys.argv[2]), sys.argv[3]
    full = sys.argv[4] == "full"  # also the chunk loop (queue=False) and a store
    kw["indicators"] = ("twin", ss.EnsembleTest(n_twins=kw.pop("n_twins")))
    devices = jax.local_devices()
    assert len(devices) == 2, devices
    assert batch_runner(nominal_batch).n_devices == 2
    # Inside jax.default_device only that device is used.
    with jax.default_device(devices[1]):
        assert batch_runner(nominal_batch).devices == (devices[1],)
    # Default chunks: an equal share of the points per device, rounded up to a power of
    # two and at least 8 (grids of similar sizes share their compiled programs).
    assert chunk_size_for(10, None, 2**30) == 8
    assert chunk_size_for(6, None, 2**30) == 8
    assert chunk_size_for(40, None, 2**30) == 32
    assert chunk_size_for(1000, None, 2**30) == 128
    assert chunk_size_for(10, 7, 2**30) == 7

    # The queue: outputs in the order of the batches, whichever device ran them; an
    # error in one batch is raised in the caller; the workers compute under the
    # caller's x64 setting.
    runner = batch_runner(lambda b, p, n: b * p + n, devices)
    with jax.enable_x64(True):
        outs = runner.map([np.full(2, float(i)) for i in range(7)], (2.0, 1.0))
    assert [o.tolist() for o in outs] == [[2.0 * i + 1] * 2 for i in range(7)], outs
    assert all(o.dtype == np.float64 for o in outs)
    def fail(b, p, n):
        if b.shape[0] == 4:
            raise RuntimeError("batch 3")
        return b
    try:
        batch_runner(fail, devices).map([np.zeros(i + 1) for i in range(6)], (0, 0))
    except RuntimeError as e:
        assert str(e) == "batch 3"
    else:
        raise AssertionError("no error")

    # One program over both devices: device d computes fn(stacked[d], *context), under
    # the caller's x64 setting; the context's arrays replicated, its numbers static.
    call = sharded_call(lambda b, p, n: {"y": b["x"] * p + n, "n": b["n"] + 1}, devices)
    assert call is sharded_call(call.fn, devices) and call.n_devices == 2
    with jax.enable_x64(True):
        out = call({"x": np.arange(4.0).reshape(2, 2), "n": np.array([3, 5], np.int32)},
                   (2.0, np.ones(2)))
    assert out["y"].tolist() == [[1.0, 3.0], [5.0, 7.0]], out
    assert out["y"].dtype == np.float64 and out["n"].tolist() == [4, 6]

    if full:
        # The queue of solves and the chunk loop, called directly, on one device and on
        # both: bitwise the same.
        dt = np.dtype("float64")
        system = models.TwoMassBelt()
        grid = make_grid(system, {k: kw[k] for k in ("v0", "T01", "T02")})
        with jax.enable_x64(True):
            protocol = resolve_protocol(
                Protocol(t_end=kw["t_end"], t_transient=kw["t_transient"]), system, dt)
            # With the maxima (a monitor in the nominal pass, a trailing buffer dimension).
            numerics = resolve_numerics(Numerics(), resolve_indicators(
                ("twin", "maxima"), t_transient=kw["t_transient"], t_end=kw["t_end"], dtype=dt))
            size = chunk_size_for(grid.size, 3, 2**30)
            context = (template_of(system), protocol, numerics)
            one, *others = [
                run_chunks(Sweep(sweep, context, size, dt, d), grid.points)
                for sweep in (CLASSIFY_QUEUED, CLASSIFY)
                for d in (devices[:1], None)
            ]
        assert one["maxima"].shape[1:] == (2, 32) and (one["n_maxima"] > 0).all()
        for name in one:
            for other in others:
                assert one[name].dtype == other[name].dtype, name
                assert np.array_equal(one[name], other[name], equal_nan=True), name

    # classify_grid (the queue of solves; the twin test and its ensemble; with the
    # maxima in the slow part) and simulate on both devices and on one: bitwise the same.
    if full:
        kw["indicators"] = (*kw["indicators"], "maxima")
    ds, tr = ss.classify_grid(**kw), ss.simulate(**sim)
    with jax.default_device(devices[0]):
        assert batch_runner(nominal_batch).n_devices == 1
        ds_one, tr_one = ss.classify_grid(**kw), ss.simulate(**sim)
    assert (ds.status == 0).all() and (not full or (ds.n_maxima > 0).all())
    assert set(ds.data_vars) == set(ds_one.data_vars)
    for name in ds.data_vars:
        assert ds[name].dtype == ds_one[name].dtype, name
        assert np.array_equal(ds[name].values, ds_one[name].values, equal_nan=True), name
    for name in ("position", "velocity", "stuck"):
        assert np.array_equal(getattr(tr, name).values, getattr(tr_one, name).values), name
    if full:
        stored = ss.classify_grid(**kw, store=store)
        for name in ("amplitude", "chaos_probability", "divergence_median", "maxima"):
            assert np.array_equal(ds[name].values, stored[name].values, equal_nan=True), name
    print(json.dumps({"variables": sorted(ds.data_vars), "points": int(ds.status.size)}))
    """
)


@pytest.mark.parametrize(
    "part", ["queue", pytest.param("full", marks=pytest.mark.slow)], ids=["queue", "full"]
)
def test_two_devices_give_the_results_of_one(tmp_path, part):
    """The default form (the queue of solves) through ``classify_grid`` and ``simulate``;
    ``full``: also the queue and the chunk loop called directly, and a store (slow:
    their own compilations)."""
    env = {
        **os.environ,
        "JAX_PLATFORMS": "cpu",
        "XLA_FLAGS": "--xla_force_host_platform_device_count=2",
    }
    args = [json.dumps(KW), json.dumps(SIM), str(tmp_path / "s"), part]
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, *args],
        env=env,
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["points"] == 8 and {"chaos_probability", "divergence"} <= set(got["variables"])
    assert ("maxima" in got["variables"]) == (part == "full")
    # This process on one of its devices: the default chunk is the grid's share.
    with jax.default_device(jax.devices()[0]):
        assert batch_runner(nominal_batch).n_devices == 1
        assert chunk_size_for(10, None, 2**30) == 16


def test_single_device_runner():
    device = jax.devices()[0]
    runner = batch_runner(nominal_batch, (device,))
    assert runner is batch_runner(nominal_batch, (device,))  # cached: no recompilation
    assert runner.n_devices == 1
    assert runner.fn is nominal_batch
    assert runner.map([], ()) == []
    with pytest.raises(ValueError, match="at least one"):
        batch_runner(nominal_batch, devices=[])
    with pytest.raises(ValueError, match="at least one"):
        sharded_call(nominal_batch, devices=[])
