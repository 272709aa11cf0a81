"""Stores: streaming to disk, resume after SIGKILL, refusals, damaged files, full disk,
read-only directories, several processes, failure summary and progress."""

import errno
import io
import json
import logging
import os
import re
import signal
import stat
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import jax
import numpy as np
import pytest
import xarray as xr
from _datasets import computed_chunks, same

import stickslip_jax as ss
import stickslip_jax.io._files as files_module
import stickslip_jax.io._store as store_module
from stickslip_jax.sweep import Progress, chunk_size_for

# 8 points in 4 chunks of 2; short protocol so every test is quick.
KW = {
    "v0": [1.0, 2.5, 3.0, 3.5],
    "T01": [10.0, 30.0],
    "T02": 19.62,
    "t_end": 20.0,
    "t_transient": 10.0,
    "chunk_size": 2,
}
N_CHUNKS = 4
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted run, without a store."""
    return ss.classify_grid(**KW)


def chunk_files(path: Path) -> dict[str, tuple[int, int, int]]:
    """``name -> (inode, mtime_ns, size)`` of the chunk files."""
    return {
        p.name: (p.stat().st_ino, p.stat().st_mtime_ns, p.stat().st_size)
        for p in sorted(path.glob("chunk-*.nc"))
    }


def tmp_files(path: Path) -> list[str]:
    return sorted(p.name for p in path.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture(scope="module")
def subprocess_env(tmp_path_factory):
    """Environment of the sweeps run in subprocesses: CPU, one device, and a persistent
    compilation cache shared between them (the second and later ones skip compiling)."""
    cache = tmp_path_factory.mktemp("jax_cache")

    def env(**extra) -> dict:
        env = {
            **os.environ,
            "JAX_PLATFORMS": "cpu",
            "JAX_COMPILATION_CACHE_DIR": str(cache),
            "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
            "JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES": "0",
            **extra,
        }
        env.pop("XLA_FLAGS", None)
        return env

    return env


SWEEP_SCRIPT = textwrap.dedent(
    """
    import json, logging, sys
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(message)s")
    import stickslip_jax as ss
    kw = json.loads(sys.argv[1])
    ds = ss.classify_grid(**kw)
    print(json.dumps({"status": ds.status.values.ravel().tolist(),
                      "divergence": ds.divergence.values.ravel().tolist()}))
    """
)


def test_store_streams_and_resumes_identically(tmp_path, reference, caplog):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep"
    first = ss.classify_grid(**KW, store=path)
    assert computed_chunks(caplog.text) == N_CHUNKS
    assert (path / "manifest.json").exists()
    assert sorted(chunk_files(path)) == [f"chunk-{i:06d}.nc" for i in range(N_CHUNKS)]
    assert tmp_files(path) == []
    same(first, reference)

    before = chunk_files(path)
    caplog.clear()
    again = ss.classify_grid(**KW, store=str(path))
    assert computed_chunks(caplog.text) == 0
    assert chunk_files(path) == before
    same(again, reference)
    same(ss.combine_store(path), reference)

    status = ss.store_status(path)
    assert status.complete and status.done == tuple(range(N_CHUNKS))
    assert status.points_done == 8 and status.chunk_size == 2
    assert status.status_counts["ok"] == int((reference.status == 0).sum())


def test_sigkill_then_resume(tmp_path, reference, caplog, subprocess_env):
    path = tmp_path / "killed"
    args = json.dumps({**KW, "store": str(path)})
    proc = subprocess.Popen(
        [sys.executable, "-c", SWEEP_SCRIPT, args],
        env=subprocess_env(STICKSLIP_JAX_TEST_CHUNK_SLEEP="2"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=ROOT,
    )
    try:
        deadline = time.monotonic() + 240
        while not list(path.glob("chunk-*.nc")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no chunk written in time"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    survived = chunk_files(path)
    assert 1 <= len(survived) < N_CHUNKS
    # Left-overs of the dead writer (its pid) are cleaned; others' are kept.
    stale = path / f".chunk-000003.nc~{files_module.host()}~{proc.pid}~abcd.tmp"
    stale.write_bytes(b"partial")
    foreign = path / ".chunk-000003.nc~otherhost~1~abcd.tmp"
    foreign.write_bytes(b"partial")

    caplog.set_level(logging.INFO, logger="stickslip_jax")
    resumed = ss.classify_grid(**KW, store=path)
    assert computed_chunks(caplog.text) == N_CHUNKS - len(survived)
    same(resumed, reference)
    after = chunk_files(path)
    assert {k: after[k] for k in survived} == survived  # not rewritten
    assert len(after) == N_CHUNKS
    assert not stale.exists() and foreign.exists()


def test_other_configuration_is_refused(tmp_path, reference):
    path = tmp_path / "sweep"
    ss.classify_grid(**KW, store=path)
    manifest = (path / "manifest.json").read_bytes()
    files = chunk_files(path)
    cases = {
        "protocol.t_end": {"t_end": 25.0},
        "grid.axes.v0": {"v0": [1.0, 2.5, 3.0, 3.6]},
        "grid.scalars.T02": {"T02": 20.0},
        "layout.chunk_size": {"chunk_size": 4},
        "numerics.rtol": {"rtol": 1e-7},
        "numerics.dtype": {"dtype": "float32"},
        "numerics.solver": {"solver": __import__("diffrax").Dopri5()},
    }
    for key, change in cases.items():
        with pytest.raises(ss.StoreError, match=re.escape(key)) as info:
            ss.classify_grid(**{**KW, **change}, store=path)
        assert isinstance(info.value, ValueError)
        assert "Refusing to mix or overwrite" in str(info.value)
    with pytest.raises(ss.StoreError, match="chunk_size=2"):
        ss.classify_grid(**{**KW, "chunk_size": 3}, store=path)

    # Another package version (as if upgraded between the runs).
    content = json.loads(manifest)
    content["config"]["versions"]["stickslip_jax"] = "0.0.1"
    (path / "manifest.json").write_text(json.dumps(content))
    with pytest.raises(ss.StoreError, match=r"versions\.stickslip_jax: '0\.0\.1' -> "):
        ss.classify_grid(**KW, store=path)
    with pytest.raises(ss.StoreError, match=r"written by stickslip_jax 0\.0\.1"):
        ss.combine_store(path)
    (path / "manifest.json").write_bytes(manifest)
    assert chunk_files(path) == files  # nothing touched
    same(ss.classify_grid(**KW, store=path), reference)

    # A directory that is not a store is never written into.
    other = tmp_path / "not_a_store"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ss.StoreError, match="not a stickslip_jax store"):
        ss.classify_grid(**KW, store=other)
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    with pytest.raises(ss.StoreError, match="not a directory"):
        ss.classify_grid(**KW, store=other / "notes.txt")


def test_refusal_names_where_a_long_axis_differs(tmp_path):
    """Two axes of one length and the same ends: the refusal says where they differ
    (it read '5 values 1.0 .. 3.5 -> 5 values 1.0 .. 3.5'; the Zarr store's refusal
    is the same function's)."""
    v0 = [1.0, 2.5, 2.75, 3.0, 3.5]
    ss.classify_grid(**{**KW, "v0": v0}, store=tmp_path / "sweep")
    with pytest.raises(ss.StoreError) as info:
        ss.classify_grid(**{**KW, "v0": [1.0, 2.5, 2.8, 3.0, 3.5]}, store=tmp_path / "sweep")
    assert "grid.axes.v0: 5 values 1.0 .. 3.5 -> 5 values 1.0 .. 3.5" in str(info.value)
    assert "(first difference at index 2: 2.75 -> 2.8)" in str(info.value)


def test_a_stray_chunk_name_is_not_a_chunk(tmp_path, reference):
    """A file named like a chunk but not as the store names them (``chunk-1.nc``, not
    ``chunk-000001.nc``) does not mark chunk 1 done: the resume computes it (it took it
    as done, then failed with FileNotFoundError opening ``chunk-000001.nc``)."""
    path = tmp_path / "sweep"
    ss.classify_grid(**KW, store=path)
    (path / "chunk-000001.nc").rename(path / "chunk-1.nc")
    assert ss.store_status(path).missing == (1,)
    same(ss.classify_grid(**KW, store=path), reference)


def test_truncated_files_give_clear_errors(tmp_path, reference, caplog):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep"
    ss.classify_grid(**KW, store=path)
    victim = path / "chunk-000001.nc"
    data = victim.read_bytes()
    victim.write_bytes(data[: len(data) // 2])
    files = chunk_files(path)
    with pytest.raises(ss.StoreError, match=r"chunk-000001\.nc.*delete this file") as info:
        ss.classify_grid(**KW, store=path)
    assert isinstance(info.value, ValueError)
    # The status tool reports it: damaged, not done, never used.
    status = ss.store_status(path)
    assert status.damaged == (1,) and status.delete_to_repair == (victim,)
    assert status.done == (0, 2, 3) and status.missing == (1,) and not status.complete
    assert status.points_done == 6
    assert sum(status.status_counts.values()) == 6
    # Two damaged files: one message names both, and so does every reader.
    second = path / "chunk-000003.nc"
    second.write_bytes(second.read_bytes()[:100])
    files = chunk_files(path)
    both = r"2 chunk files .*chunk-000001\.nc.*chunk-000003\.nc.*delete these files"
    with pytest.raises(ss.StoreError, match=both) as info:
        ss.classify_grid(**KW, store=path)
    assert info.value.delete_to_repair == (victim, second)  # for a script
    with pytest.raises(ss.StoreError, match=both):
        ss.combine_store(path)
    status = ss.store_status(path)
    assert status.damaged == (1, 3) and status.delete_to_repair == (victim, second)
    assert chunk_files(path) == files  # detected, not deleted or overwritten

    # Deleting the damaged files recomputes those chunks only.
    for name in status.delete_to_repair:
        name.unlink()
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 2

    # A chunk file of another store is detected by its fingerprint.
    other = tmp_path / "other"
    ss.classify_grid(**{**KW, "alpha": 0.4}, store=other)
    (path / "chunk-000002.nc").write_bytes((other / "chunk-000002.nc").read_bytes())
    with pytest.raises(ss.StoreError, match="fingerprint"):
        ss.classify_grid(**KW, store=path)

    # A damaged manifest.
    manifest = path / "manifest.json"
    manifest.write_text(manifest.read_text()[:100])
    with pytest.raises(ss.StoreError, match=r"manifest.*unreadable"):
        ss.classify_grid(**KW, store=path)


# 12 points and the default chunk size: 8 on two or more devices, 16 on one.
KW12 = {
    "v0": [0.6, 1.0, 2.5],
    "T01": [0.5, 10.0, 20.0, 30.0],
    "T02": 19.62,
    "t_end": 20.0,
    "t_transient": 10.0,
}


@pytest.mark.parametrize("kind", ["folder", "zarr"])
def test_a_store_resumes_with_its_own_chunk_size(tmp_path, caplog, kind):
    """A store written with the default chunk size resumes where the default differs
    (one device, as on a machine with fewer cores: a login node, another job of an
    array) with the store's chunk size and the same results bit for bit; an explicit
    other ``chunk_size`` is still refused."""
    if len(jax.local_devices()) < 2:
        pytest.skip("needs two devices (the default chunk size then differs on one)")
    if kind == "zarr":
        pytest.importorskip("zarr")
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / ("sweep.zarr" if kind == "zarr" else "sweep")
    with pytest.raises(ss.StoreIncompleteError):  # half of it, on all devices
        ss.classify_grid(**KW12, store=path, process_index=0, process_count=2, wait=0)
    status = ss.store_status(path)
    assert status.chunk_size == 8 and status.done == (0,) and status.missing == (1,)
    with jax.default_device(jax.local_devices()[0]):  # one device from here on
        assert chunk_size_for(12, None, 2**30) == 16  # the default here
        with pytest.raises(ss.StoreError, match=r"layout\.chunk_size: 8 -> 4.*chunk_size=8"):
            ss.classify_grid(**KW12, chunk_size=4, store=path)
        caplog.clear()
        resumed = ss.classify_grid(**KW12, store=path)
    assert "resuming with its chunk_size=8 (the default here would be 16)" in caplog.text
    assert computed_chunks(caplog.text) == 1 and resumed.attrs["chunk_size"] == 8
    reference = ss.classify_grid(**KW12)  # no store, all devices
    assert reference.attrs["chunk_size"] == 8
    same(resumed, reference)
    same(ss.combine_store(path), reference)


def test_read_only_directory(tmp_path, reference, caplog, monkeypatch):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep"
    # Half of the sweep: process 0 of 2 stores chunks 0 and 2, then gives up waiting.
    with pytest.raises(ss.StoreIncompleteError, match=r"2 chunk\(s\) of other processes"):
        ss.classify_grid(**KW, store=path, process_index=0, process_count=2, wait=0)
    files = chunk_files(path)
    assert sorted(files) == ["chunk-000000.nc", "chunk-000002.nc"]

    mode = path.stat().st_mode
    path.chmod(stat.S_IRUSR | stat.S_IXUSR)
    if os.geteuid() == 0:  # root ignores the mode bits: simulate the refusal
        real = files_module.create_tmp

        def denied(directory, name):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(directory))

        monkeypatch.setattr(files_module, "create_tmp", denied)
    try:
        caplog.clear()
        with pytest.raises(
            PermissionError, match=r"2 chunk file\(s\) already in the store are intact"
        ):
            ss.classify_grid(**KW, store=path)
        assert chunk_files(path) == files
    finally:
        path.chmod(mode)
        if os.geteuid() == 0:
            monkeypatch.setattr(files_module, "create_tmp", real)
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 2

    # A complete store can be read from a read-only directory.
    path.chmod(stat.S_IRUSR | stat.S_IXUSR)
    try:
        same(ss.classify_grid(**KW, store=path), reference)
    finally:
        path.chmod(mode)


@pytest.mark.parametrize("failure", ["enospc", "hdf5"])
def test_full_disk(tmp_path, reference, caplog, monkeypatch, failure):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep"
    real = files_module.write_netcdf
    calls = []

    def full_after_two(ds, tmp, encoding):
        calls.append(tmp)
        if len(calls) <= 2:
            return real(ds, tmp, encoding)
        Path(tmp).write_bytes(b"\x89HDF\r\n partial")  # what a full disk leaves
        if failure == "enospc":
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        raise RuntimeError("NetCDF: HDF error")  # netCDF4 reports no errno

    monkeypatch.setattr(files_module, "write_netcdf", full_after_two)
    monkeypatch.setattr(
        store_module.shutil, "disk_usage", lambda p: type("U", (), {"free": 1024})()
    )
    with pytest.raises(OSError, match=r"2 chunk file\(s\) already in the store are intact") as info:
        ss.classify_grid(**KW, store=path)
    assert info.value.errno == errno.ENOSPC
    assert "free some disk space" in str(info.value) and "1024 bytes free" in str(info.value)
    assert sorted(chunk_files(path)) == ["chunk-000000.nc", "chunk-000001.nc"]
    assert tmp_files(path) == []  # the partial file is removed

    monkeypatch.undo()
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 2


def test_two_processes_split_a_sweep(tmp_path, reference, caplog, subprocess_env):
    path = tmp_path / "shared"
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                SWEEP_SCRIPT,
                json.dumps({**KW, "store": str(path), "process_index": i, "process_count": 2}),
            ],
            env=subprocess_env(),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=ROOT,
        )
        for i in range(2)
    ]
    results = [p.communicate(timeout=300) for p in procs]
    for p, (out, err) in zip(procs, results, strict=True):
        assert p.returncode == 0, err
        assert computed_chunks(err) == 2  # its own chunks only
        got = json.loads(out)
        assert got["status"] == reference.status.values.ravel().tolist()
        np.testing.assert_array_equal(got["divergence"], reference.divergence.values.ravel())
    for i in range(N_CHUNKS):
        with xr.open_dataset(path / f"chunk-{i:06d}.nc") as chunk:
            assert chunk.attrs["process_index"] == i % 2
    # The combine step: a plain call (or combine_store) computes nothing.
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 0
    same(ss.combine_store(path), reference)


def test_incomplete_store_and_process_arguments(tmp_path, reference, caplog):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep"
    with pytest.raises(
        ss.StoreIncompleteError, match=r"missing after waiting 0\.2 s \(0, 2\)"
    ) as e:
        ss.classify_grid(**KW, store=path, process_index=1, process_count=2, wait=0.2)
    assert "2 chunks are stored (2 computed in this call)" in str(e.value)
    with pytest.raises(ss.StoreIncompleteError, match=r"missing 2 of 4 chunks \(0, 2\)"):
        ss.combine_store(path)
    assert ss.store_status(path).missing == (0, 2)
    # process_count=1 repairs it (e.g. after the other process died).
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 2

    for bad in (
        {"process_index": 0},
        {"process_count": 2},
        {"wait": 1.0},
    ):
        with pytest.raises(ValueError, match="give `store=`"):
            ss.classify_grid(**KW, **bad)
    for bad, msg in (
        ({"process_index": 2, "process_count": 2}, "process_index"),
        ({"process_index": -1, "process_count": 2}, "process_index"),
        ({"process_count": 0}, "process_count"),
        ({"process_count": 1.5}, "process_count"),
        ({"wait": -1}, "wait"),
    ):
        with pytest.raises(ValueError, match=msg):
            ss.classify_grid(**KW, store=tmp_path / "never", **bad)
    assert not (tmp_path / "never").exists()


def test_failure_isolation_summary(tmp_path, capsys):
    path = tmp_path / "failing"
    ds = ss.classify_grid(**KW, max_steps=500, store=path, progress=True)
    err = capsys.readouterr().err
    status = ds.status.values.ravel()
    n_ok, n_max = int((status == 0).sum()), int((status == 1).sum())
    assert n_ok > 0 and n_max > 0 and n_ok + n_max == status.size  # the sweep went on
    summary = f"8 points: ok {n_ok}, max_steps_reached {n_max}; 4 chunk(s) computed"
    assert summary in err
    counts = ss.store_status(path).status_counts
    assert counts == {
        "ok": n_ok,
        "max_steps_reached": n_max,
        "nonfinite": 0,
        "escaped": 0,
        "solver_error": 0,
    }
    assert np.isnan(ds.divergence.values[ds.status.values != 0]).all()
    # Quiet in a log: a line after the first chunk, the last one, the summary.
    assert len(err.strip().splitlines()) <= 4, err
    ss.classify_grid(**KW, max_steps=500, store=path, progress=True)
    assert "resuming: 8/8 points already done" in capsys.readouterr().err


def test_store_must_be_a_path(tmp_path, monkeypatch):
    """An empty path is refused (it wrote a store into the current directory), and so
    is a store that is no path, naming `store` (it was pathlib's TypeError)."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match="`store` must name a directory"):
        ss.classify_grid(**KW, store="")
    assert list(tmp_path.iterdir()) == []
    for store in (123, b"sweep", ["sweep"]):
        with pytest.raises(TypeError, match="`store` must be a path"):
            ss.classify_grid(**KW, store=store)
    assert list(tmp_path.iterdir()) == []


class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_lines():
    log = io.StringIO()
    bar = Progress(1000, stream=log, log_interval=3600, label="sweep")
    for _ in range(100):
        bar(10, 1000)
    bar.finish("1000 points: ok 1000")
    lines = log.getvalue().splitlines()
    assert len(lines) == 4, lines  # start, first chunk, end, summary
    assert lines[0].startswith("sweep:   0%") and "0/1000" in lines[0]
    assert lines[1].startswith("sweep:   1%") and "10/1000" in lines[1]
    assert lines[2].startswith("sweep: 100%") and "1000/1000" in lines[2]
    assert "points/s" in lines[2]
    assert lines[3] == "[sweep] 1000 points: ok 1000"

    tty = _Tty()
    bar = Progress(4, stream=tty, refresh=0.0)
    bar.start(4, initial=2)
    bar(1)
    bar(1)
    bar.finish()
    text = tty.getvalue()
    assert "resuming: 2/4 points already done" in text
    assert "\rstickslip_jax:  75%" in text and "3/4" in text
    assert text.endswith("\n")

    quiet = io.StringIO()
    bar = Progress(4, stream=quiet, enabled=False)
    bar(4)
    bar.finish("done")
    assert quiet.getvalue() == ""


def test_progress_rate_excludes_compilation():
    """The first chunk (compilation) and compile time reported later by JAX are not in
    the rate: 0.45 s of compilation in 0.5 s between two reports leaves the rate high."""
    import jax.monitoring

    log = io.StringIO()
    bar = Progress(1000, stream=log, log_interval=0.0)
    bar(10)  # the first chunk: the clock starts here
    time.sleep(0.5)
    jax.monitoring.record_event_duration_secs("/jax/core/compile/backend_compile_duration", 0.45)
    bar(10)
    assert bar.rate > 40.0  # 10 points in ~0.05 s, not in 0.5 s (20 points/s)
    eta = log.getvalue().splitlines()[-1]
    assert re.search(r"<00:0\d,", eta), eta  # ETA seconds, not minutes
    # Compilation after the last draw (a later pass) still leaves the closing line.
    time.sleep(0.3)
    jax.monitoring.record_event_duration_secs("/jax/core/compile/backend_compile_duration", 0.25)
    n_lines = len(log.getvalue().splitlines())
    bar.finish("done")
    lines = log.getvalue().splitlines()
    assert len(lines) == n_lines + 2 and "20/1000" in lines[-2], lines


def test_progress_counts_parallel_compilations_once():
    """Two devices compile at the same time in two threads: 0.4 s each within 0.5 s of
    wall time is 0.4 s of compilation, not 0.8 s (which would leave no time at all and a
    rate without bound)."""
    import threading

    import jax.monitoring

    bar = Progress(1000, stream=io.StringIO(), log_interval=0.0)
    try:
        bar(10)  # the first chunk: the clock starts here
        time.sleep(0.5)
        together = threading.Barrier(2)

        def compile_on_a_device():
            together.wait()
            jax.monitoring.record_event_duration_secs(
                "/jax/core/compile/backend_compile_duration", 0.4
            )

        threads = [threading.Thread(target=compile_on_a_device) for _ in range(2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        bar(10)
        assert 25.0 < bar.rate < 1000.0  # 10 points in about 0.1 s
    finally:
        bar.finish("done")  # an open bar would shift the next test's bars


@pytest.mark.parametrize("kind", ["folder", "zarr"])
def test_a_store_records_how_it_was_computed(tmp_path, monkeypatch, kind):
    """A store records the backend and XLA settings its results were computed with
    (``compute``); a call computing otherwise (here: XLA's own loop threshold, as in a
    process that started JAX before the package) is refused by name, not mixed in. A
    store written before they were recorded (no ``compute`` section) still resumes."""
    import stickslip_jax.io._resume as resume_module
    from stickslip_jax._setup import compute_settings

    if jax.default_backend() != "cpu":
        pytest.skip("the XLA settings recorded are the CPU's")
    if kind == "zarr":
        pytest.importorskip("zarr")
    name, old = ("s.zarr", "old.zarr") if kind == "zarr" else ("s", "old")
    here = compute_settings(jax.local_devices())
    assert here["backend"] == "cpu" and set(here) == {
        "backend",
        "xla_cpu_loop_kernel_bytes",
        "xla_cpu_vector_width",
    }
    kw = {**KW, "v0": [1.0, 2.5]}
    reference = ss.classify_grid(**kw)
    with pytest.raises(ss.StoreIncompleteError):  # half of it
        ss.classify_grid(**kw, store=tmp_path / name, process_index=0, process_count=2, wait=0)
    recorded = ss.store_status(tmp_path / name).config["compute"]
    assert recorded == here
    other = {**here, "xla_cpu_loop_kernel_bytes": 3 * here["xla_cpu_loop_kernel_bytes"]}
    monkeypatch.setattr(resume_module, "compute_settings", lambda devices: other)
    with pytest.raises(ss.StoreError, match=r"compute\.xla_cpu_loop_kernel_bytes: \d+ -> \d+") as e:
        ss.classify_grid(**kw, store=tmp_path / name)
    assert "STICKSLIP_JAX_LOOP_KERNELS" in str(e.value)
    # Written as before (nothing recorded), resumed as now.
    monkeypatch.setattr(resume_module, "compute_settings", lambda devices: {})
    with pytest.raises(ss.StoreIncompleteError):
        ss.classify_grid(**kw, store=tmp_path / old, process_index=0, process_count=2, wait=0)
    assert "compute" not in ss.store_status(tmp_path / old).config
    monkeypatch.undo()
    same(ss.classify_grid(**kw, store=tmp_path / old), reference)
    assert "compute" not in ss.store_status(tmp_path / old).config


def test_a_clusters_workers_compute_as_the_store_records():
    """With a Dask client the store records its workers' settings (they must agree), and
    each task checks its worker against the store's (a fake client: its ``run`` is
    ``dask.distributed.Client.run``'s ``{worker: result}``)."""
    from stickslip_jax._setup import compute_settings
    from stickslip_jax.io._zarr_run import check_compute_settings, workers_compute_settings

    if jax.default_backend() != "cpu":
        pytest.skip("compares this CPU process's settings with a GPU worker's")
    here = compute_settings(jax.local_devices())

    class Client:
        def __init__(self, *results):
            self.results = results

        def run(self, fn):
            return {f"tcp://w{i}": r for i, r in enumerate(self.results)} if self.results else {}

    assert workers_compute_settings(Client(here, here)) == here
    assert workers_compute_settings(Client()) == here  # no workers yet: this process's
    gpu = {"backend": "gpu"}
    assert workers_compute_settings(Client(gpu)) == gpu
    with pytest.raises(ValueError, match="different settings"):
        workers_compute_settings(Client(here, gpu))
    check_compute_settings({"compute": here}, "s.zarr")
    check_compute_settings({}, "s.zarr")  # a store written before: nothing to check
    with pytest.raises(ss.StoreError, match="this worker computes with"):
        check_compute_settings({"compute": gpu}, "s.zarr")
