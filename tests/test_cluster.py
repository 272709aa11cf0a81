"""The Dask engine on a two-worker ``LocalCluster`` (two JAX processes): the same
Dataset as the local run, bit for bit, also when a worker is killed (SIGKILL) in the
middle of the sweep. In the default run (about 20 s here: each worker compiles the sweep,
or finds it in the persistent compilation cache). The workers have two XLA CPU devices
each where the machine has two cores (the package's default: one per core)."""

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import stickslip_jax as ss

distributed = pytest.importorskip("distributed")
pytest.importorskip("zarr")


KW = {
    "v0": [1.0, 2.5, 3.0, 3.5],
    "T01": [10.0, 30.0],
    "T02": 19.62,
    "t_end": 20.0,
    "t_transient": 10.0,
    "chunk_size": 2,
}


def same(a: xr.Dataset, b: xr.Dataset) -> None:
    a, b = a.copy(), b.copy()
    a.attrs.pop("history")
    b.attrs.pop("history")
    xr.testing.assert_identical(a, b)


@pytest.fixture(scope="module")
def reference():
    return ss.classify_grid(**KW)


@pytest.fixture
def cluster(tmp_path, monkeypatch):
    """Two worker processes, one thread each; every task sleeps 3 s after each stored
    block (the test hook) so that a worker can be killed in the middle."""
    monkeypatch.setenv("STICKSLIP_JAX_TEST_CHUNK_SLEEP", "3")
    monkeypatch.setenv("JAX_PLATFORMS", "cpu")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            local_directory=str(tmp_path / "dask"),
        ) as lc,
        distributed.Client(lc) as client,
    ):
        yield client


def test_cluster_same_as_local_and_survives_a_killed_worker(
    tmp_path, reference, cluster, monkeypatch
):
    client = cluster
    # A relative path, from a working directory the workers do not share (they were
    # started in the test's): the workers get it absolute ("no store at" before).
    monkeypatch.chdir(tmp_path)
    path = Path("sweep.zarr")
    pids = client.run(os.getpid)  # worker address -> pid
    assert len(pids) == 2
    future = client.submit(lambda: None)  # warm the scheduler
    future.result()

    import threading

    result = {}

    def sweep():
        result["ds"] = ss.classify_grid(**KW, store=path, client=client)

    thread = threading.Thread(target=sweep)
    thread.start()
    # Kill a worker once the first block is stored (its task sleeps after it).
    deadline = time.monotonic() + 300
    killed = None
    while thread.is_alive() and killed is None:
        assert time.monotonic() < deadline, "no block stored in time"
        if path.exists() and ss.store_status(path).done:
            done = ss.store_status(path).done
            killed = next(iter(pids.values()))
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.2)
    thread.join(timeout=600)
    assert killed is not None and len(done) < 4
    same(result["ds"], reference)
    status = ss.store_status(path)
    assert status.complete and status.points_done == 8
    # Blocks stored before the kill were not rewritten by the retried tasks: their
    # values are still the reference's (the whole result is, bit for bit).
    np.testing.assert_array_equal(result["ds"].n_steps.values, reference.n_steps.values)


def test_two_stores_of_one_configuration_on_one_client(tmp_path, reference, monkeypatch):
    """A second sweep of the same configuration into another store, while the first
    one's tasks are still running on the same client, computes its own store (its
    tasks' keys are not the first one's)."""
    import threading

    monkeypatch.setenv("STICKSLIP_JAX_TEST_CHUNK_SLEEP", "1")
    result = {}
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as lc,
        distributed.Client(lc) as client,
    ):

        def first():
            result["a"] = ss.classify_grid(**KW, store=tmp_path / "a.zarr", client=client)

        thread = threading.Thread(target=first)
        thread.start()
        deadline = time.monotonic() + 120
        while not ((tmp_path / "a.zarr").exists() and ss.store_status(tmp_path / "a.zarr").done):
            assert thread.is_alive() and time.monotonic() < deadline
            time.sleep(0.05)
        monkeypatch.delenv("STICKSLIP_JAX_TEST_CHUNK_SLEEP")
        b = ss.classify_grid(**KW, store=tmp_path / "b.zarr", client=client)
        thread.join(timeout=120)
    same(b, reference)
    same(result["a"], reference)


@pytest.mark.slow  # 16 s; the Dask path is the grid's (above), the points' store is
# tested by default in tests/test_points.py
def test_points_on_a_cluster(tmp_path):
    """``classify_points`` on a Dask client: its Zarr store of points (dimension
    ``point``) holds the local run's Dataset, bit for bit."""
    v0 = np.array([3.0, 1.0, 2.5, 1.0, 3.5])
    T01 = np.array([10.0, 30.0, 30.0, 30.0, 10.0])
    kw = {k: KW[k] for k in ("T02", "t_end", "t_transient", "chunk_size")}
    local = ss.classify_points(v0=v0, T01=T01, **kw)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
        ) as lc,
        distributed.Client(lc) as client,
    ):
        ds = ss.classify_points(v0=v0, T01=T01, **kw, store=tmp_path / "p.zarr", client=client)
    same(ds, local)
    assert ss.store_status(tmp_path / "p.zarr").complete
