"""The Zarr store: the template laid out as the Dataset, block regions aligned with the
Zarr chunks, the done mask and resume, lazy partial reads, refusals, read-only and full
disk, other systems, and the arguments of the Dask engine (the cluster itself:
tests/test_cluster.py)."""

import errno
import logging
import os
import re
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
import xarray as xr
from _datasets import computed_chunks, same

import stickslip_jax as ss
import stickslip_jax.io._files as files_module
import stickslip_jax.io._zarr as zarr_module
from stickslip_jax.io import block_shape, is_zarr_path

pytest.importorskip("zarr")

# 8 points, blocks of 1 x 2 (4 blocks); short protocol so every test is quick.
KW = {
    "v0": [1.0, 2.5, 3.0, 3.5],
    "T01": [10.0, 30.0],
    "T02": 19.62,
    "t_end": 20.0,
    "t_transient": 10.0,
    "chunk_size": 2,
}
N_BLOCKS = 4


@pytest.fixture(scope="module")
def reference():
    """The uninterrupted run, without a store."""
    return ss.classify_grid(**KW)


def same_opened(lazy: xr.Dataset, reference: xr.Dataset) -> None:
    """``xr.open_zarr`` of a complete store holds the reference's values: its integer
    variables read as floats (xarray masks their fill value, -1), without a NaN."""
    lazy = lazy.load().copy()
    for name, var in reference.data_vars.items():
        if var.dtype.kind == "i":
            assert lazy[name].dtype.kind == "f" and not lazy[name].isnull().any(), name
            lazy[name] = lazy[name].astype(var.dtype)
    same(lazy, reference)


def chunk_files(path) -> dict[str, int]:
    """``relative path -> mtime_ns`` of the data chunk files of the store."""
    out = {}
    for root, _, names in os.walk(path):
        for n in names:
            if not n.startswith("."):
                p = os.path.join(root, n)
                out[os.path.relpath(p, path)] = os.stat(p).st_mtime_ns
    return out


def test_block_shape_and_kind():
    assert block_shape((4, 2), 2) == (1, 2)
    assert block_shape((40, 51), 128) == (2, 51)
    assert block_shape((3, 5, 7), 20) == (1, 2, 7)
    assert block_shape((10,), 128) == (10,)
    assert block_shape((), 128) == ()
    assert is_zarr_path("a/sweep.zarr") and is_zarr_path("sweep.zarr/")
    assert is_zarr_path("a/sweep.ZARR") and is_zarr_path(Path("b.Zarr/"))
    assert not is_zarr_path("sweep") and not is_zarr_path(None)
    assert not is_zarr_path("sweep.zarr.nc")


def test_zarr_store_streams_resumes_and_reads_lazily(tmp_path, reference, caplog):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep.zarr"
    first = ss.classify_grid(**KW, store=path)
    assert computed_chunks(caplog.text) == N_BLOCKS
    same(first, reference)
    with xr.open_zarr(path) as lazy:  # the store is the Dataset
        assert lazy.divergence.chunks is not None  # dask-backed: lazy
        # Zarr chunks are the blocks (trailing dims whole): writers never share one.
        assert lazy.divergence.encoding["chunks"] == (1, 2, 2)
        assert lazy.status.encoding["chunks"] == (1, 2)
        same_opened(lazy, reference)
    with xr.open_zarr(path, mask_and_scale=False) as raw:  # the integers as they are
        assert raw.status.dtype == np.int8 and raw.stick_count.dtype == np.int32
        np.testing.assert_array_equal(raw.stick_class.values, reference.stick_class.values)
    same(ss.combine_store(path), reference)
    status = ss.store_status(path)
    assert status.complete and status.done == tuple(range(N_BLOCKS))
    assert status.points_done == 8 and status.status_counts["ok"] == int(
        (reference.status == 0).sum()
    )

    before = chunk_files(path)
    caplog.clear()
    same(ss.classify_grid(**KW, store=str(path)), reference)
    assert computed_chunks(caplog.text) == 0
    assert chunk_files(path) == before  # nothing rewritten


def test_partial_store_resumes_only_missing(tmp_path, reference, caplog):
    """Half a sweep (process 0 of 2, as one task of a job array): the store reads
    lazily as the partial result; a plain call computes only the missing blocks."""
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "half.zarr"
    with pytest.raises(ss.StoreIncompleteError, match=r"2 block\(s\) of other processes"):
        ss.classify_grid(**KW, store=path, process_index=0, process_count=2, wait=0)
    done = xr.open_zarr(path, group="stickslip_jax").done.values
    assert done.dtype == np.uint8
    done = done == 1
    want = np.zeros((4, 2), bool)
    want[[0, 2]] = True  # blocks 0 and 2: rows v0 = 1.0 and 3.0
    np.testing.assert_array_equal(done, want)
    with xr.open_zarr(path) as partial:
        div = partial.divergence.values
        np.testing.assert_array_equal(div[done], reference.divergence.values[done])
        assert np.isnan(div[~done]).all()  # not computed yet: the fill value
        # The integer variables too: missing, not 0 (which is "ok", "slip_slip", ...).
        for name in ("status", "stick_class", "chaotic", "stick_count", "n_steps"):
            values = partial[name].values
            assert np.isnan(values[~done]).all(), name
            np.testing.assert_array_equal(values[done], reference[name].values[done])
    with xr.open_zarr(path, mask_and_scale=False) as raw:  # -1: not a flag or a count
        for name in ("status", "stick_class", "stick_count"):
            assert raw[name].dtype == reference[name].dtype, name
            assert (raw[name].values[~done] == -1).all(), name
            assert raw[name].attrs["_FillValue"] == -1
    status = ss.store_status(path)
    assert status.missing == (1, 3) and status.points_done == 4
    with pytest.raises(ss.StoreIncompleteError, match=r"missing 2 of 4 chunks \(1, 3\)"):
        ss.combine_store(path)
    before = {k: v for k, v in chunk_files(path).items() if "done" not in k}
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 2
    after = chunk_files(path)
    assert all(after[k] == v for k, v in before.items())  # stored blocks not rewritten


def test_zarr_other_configuration_is_refused(tmp_path, reference):
    path = tmp_path / "sweep.zarr"
    ss.classify_grid(**KW, store=path)
    files = chunk_files(path)
    for key, change in {
        "protocol.t_end": {"t_end": 25.0},
        "grid.axes.v0": {"v0": [1.0, 2.5, 3.0, 3.6]},
        "layout.chunk_size": {"chunk_size": 4},
        "numerics.rtol": {"rtol": 1e-7},
    }.items():
        with pytest.raises(ss.StoreError, match=re.escape(key)) as info:
            ss.classify_grid(**{**KW, **change}, store=path)
        assert "Refusing to mix or overwrite" in str(info.value)
    assert chunk_files(path) == files
    other = tmp_path / "mine.zarr"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(ss.StoreError, match="not a stickslip_jax Zarr store"):
        ss.classify_grid(**KW, store=other)
    assert sorted(p.name for p in other.iterdir()) == ["notes.txt"]
    (tmp_path / "file.zarr").write_text("x")
    with pytest.raises(ss.StoreError, match="not a directory"):
        ss.classify_grid(**KW, store=tmp_path / "file.zarr")


def test_zarr_read_only_and_full_disk(tmp_path, reference, caplog, monkeypatch):
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep.zarr"
    real = zarr_module.write_region
    calls = []

    def full_after_two(ds, where, region):
        calls.append(region)
        if len(calls) <= 2:
            return real(ds, where, region)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(zarr_module, "write_region", full_after_two)
    with pytest.raises(OSError, match=r"2 block\(s\) already in the store are intact") as info:
        ss.classify_grid(**KW, store=path)
    assert info.value.errno == errno.ENOSPC and "free some disk space" in str(info.value)
    monkeypatch.undo()
    assert ss.store_status(path).done == (0, 1)

    def denied(directory, name):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(directory))

    monkeypatch.setattr(files_module, "create_tmp", denied)  # a read-only store
    with pytest.raises(PermissionError, match=r"2 block\(s\) already .* make the store writable"):
        ss.classify_grid(**KW, store=path)
    monkeypatch.undo()
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 2
    monkeypatch.setattr(files_module, "create_tmp", denied)
    same(ss.classify_grid(**KW, store=path), reference)  # complete: read without writing


def test_an_empty_directory_made_beforehand_is_used(tmp_path, reference):
    """``mkdir sweep.zarr`` before the run (as the netCDF folder allows): the store is
    made there (it was refused as "an empty directory"); reading it alone still is."""
    path = tmp_path / "sweep.zarr"
    path.mkdir()
    with pytest.raises(ss.StoreError, match="is an empty directory"):
        ss.combine_store(path)
    same(ss.classify_grid(**KW, store=path), reference)


def test_an_interrupted_template_leaves_nothing(tmp_path, monkeypatch):
    """Ctrl-C while the template is built leaves no temporary template behind."""
    interrupted = mock.Mock(side_effect=KeyboardInterrupt)
    monkeypatch.setattr(zarr_module.require_zarr(), "consolidate_metadata", interrupted)
    with pytest.raises(KeyboardInterrupt):
        ss.classify_grid(**KW, store=tmp_path / "sweep.zarr")
    assert list(tmp_path.iterdir()) == []


def test_zarr_store_of_another_system(tmp_path):
    """Variables are written from the declared ones and the output shapes, for any
    system (here one oscillator and a 1-D grid)."""
    system = ss.models.SingleMassBelt()
    kw = {"v0": [0.5, 1.0, 1.5], "t_end": 20.0, "t_transient": 10.0, "chunk_size": 2}
    ref = ss.classify_grid(system, **kw)
    path = tmp_path / "single.zarr"
    same(ss.classify_grid(system, **kw, store=path), ref)
    with xr.open_zarr(path) as lazy:
        same_opened(lazy, ref)


def test_engine_arguments(tmp_path, monkeypatch):
    client = object()  # checked before it is used
    with pytest.raises(ValueError, match=r"give store='\.\.\.\.zarr'"):
        ss.classify_grid(**KW, client=client)
    with pytest.raises(ValueError, match="needs a Zarr store"):
        ss.classify_grid(**KW, client=client, store=tmp_path / "folder")
    with pytest.raises(ValueError, match="leave `process_index`"):
        ss.classify_grid(
            **KW, client=client, store=tmp_path / "s.zarr", process_index=0, process_count=2
        )
    monkeypatch.setitem(sys.modules, "zarr", None)  # zarr not installed
    with pytest.raises(ImportError, match=re.escape("pip install 'stickslip_jax[zarr]'")):
        ss.classify_grid(**KW, store=tmp_path / "t.zarr")


@pytest.mark.slow
def test_zarr_sigkill_then_resume(tmp_path, reference, caplog):
    """A sweep killed (SIGKILL) between two blocks loses nothing stored; the resumed
    call computes the rest only and returns the uninterrupted run's Dataset."""
    import json
    import signal
    import subprocess
    import textwrap
    import time
    from pathlib import Path

    path = tmp_path / "killed.zarr"
    script = textwrap.dedent(
        """
        import json, sys
        import stickslip_jax as ss
        ss.classify_grid(**json.loads(sys.argv[1]))
        """
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu", "STICKSLIP_JAX_TEST_CHUNK_SLEEP": "2"}
    env.pop("XLA_FLAGS", None)
    proc = subprocess.Popen(
        [sys.executable, "-c", script, json.dumps({**KW, "store": str(path)})],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        cwd=Path(__file__).resolve().parents[1],
    )
    try:
        deadline = time.monotonic() + 300
        while not (path.exists() and ss.store_status(path).done):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no block stored in time"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.communicate()
    assert proc.returncode == -signal.SIGKILL
    survived = ss.store_status(path).done
    assert 1 <= len(survived) < N_BLOCKS
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == N_BLOCKS - len(survived)


@pytest.mark.slow
def test_zarr_store_of_a_single_point(tmp_path):
    """No swept parameter: one block of one point, region of no dimensions."""
    kw = {"v0": 1.0, "T01": 30.0, "T02": 19.62, "t_end": 20.0, "t_transient": 10.0}
    ref = ss.classify_grid(**kw)
    path = tmp_path / "point.zarr"
    same(ss.classify_grid(**kw, store=path), ref)
    with xr.open_zarr(path) as lazy:
        same_opened(lazy, ref)
    assert ss.store_status(path).done == (0,)


def test_zarr_store_with_trailing_dimensions_and_an_ensemble(tmp_path):
    # Variables with an extra trailing dimension (the maxima buffer) and the twin
    # ensemble's categories go through the Zarr store as through memory, on another
    # system too.
    indicators = ("twin", ss.MaximaIndicator(max_maxima=9, max_order=3), ss.EnsembleTest(n_twins=2))
    kw = {"v0": [0.6, 1.0, 1.4], "t_end": 20.0, "t_transient": 10.0, "chunk_size": 2}
    system = ss.models.SingleMassBelt()
    want = ss.classify_grid(system, **kw, indicators=indicators)
    got = ss.classify_grid(system, **kw, indicators=indicators, store=tmp_path / "s.zarr")
    assert want["maxima"].dims[-1] == "maximum" and want.sizes["maximum"] == 9
    same(want, got)
    same_opened(xr.open_zarr(tmp_path / "s.zarr"), want)


def test_zarr_suffix_in_any_case(tmp_path, reference):
    """``.ZARR`` names a Zarr store too (not, silently, a netCDF folder)."""
    path = tmp_path / "upper.ZARR"
    same(ss.classify_grid(**KW, store=path), reference)
    assert (path / ".zgroup").is_file() and not (path / "manifest.json").exists()
    assert ss.store_status(path).complete
    same(ss.combine_store(path), reference)
    old = tmp_path / "folder.ZARR"  # a netCDF folder under such a name is named as one
    old.mkdir()
    (old / "manifest.json").write_text("{}")
    with pytest.raises(ss.StoreError, match="is a netCDF-folder store"):
        ss.store_status(old)


def test_status_of_no_store_says_so(tmp_path):
    """The readers say what they found; only a call that would write says it refuses."""
    for name in ("nope", "nope.zarr", "nope.ZARR"):
        for read in (ss.store_status, ss.combine_store):
            with pytest.raises(ss.StoreError, match="no store at") as info:
                read(tmp_path / name)
            assert "refusing to write" not in str(info.value)
    mine = tmp_path / "mine.zarr"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(ss.StoreError, match="not a stickslip_jax Zarr store") as info:
        ss.store_status(mine)
    assert "refusing to write" not in str(info.value)
    with pytest.raises(ss.StoreError, match="refusing to write into it"):
        ss.classify_grid(**KW, store=mine)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


def test_zarr_damaged_blocks_are_never_used(tmp_path, reference, caplog):
    """A chunk file truncated or deleted outside stickslip_jax: found (the checksum, the
    file listing), never used, nothing deleted; the status tool lists the blocks, and
    deleting the named done markers recomputes them."""
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    path = tmp_path / "sweep.zarr"
    ss.classify_grid(**KW, store=path)

    def truncate(name):
        data = (path / name).read_bytes()
        (path / name).write_bytes(data[: len(data) // 2])

    truncate("status/1.0")  # block 1 (rows of v0 = 2.5)
    truncate("amplitude/2.0.0")  # block 2: decodes to garbage without its checksum
    (path / "stick_class" / "3.0.0").unlink()  # block 3
    files = chunk_files(path)
    markers = [path / "stickslip_jax" / "done" / f"{i}.0" for i in (1, 2, 3)]
    status = ss.store_status(path)  # reads the status chunks; lists every file
    assert status.damaged == (1, 3) and status.done == (0, 2) and not status.complete
    assert status.delete_to_repair == (markers[0], markers[2])
    assert status.points_done == 4 and sum(status.status_counts.values()) == 4
    found = (
        r"3 block\(s\) of Zarr store .* damaged \(block 1: status: .*block 2: amplitude: "
        r".*block 3: chunk file\(s\) missing: stick_class/3\.0\.0\).*nothing damaged was "
        r"used; delete the blocks' done marker\(s\) .*done/1\.0.*done/2\.0.*done/3\.0"
    )
    with pytest.raises(ss.StoreError, match=found) as info:
        ss.classify_grid(**KW, store=path)
    assert info.value.delete_to_repair == tuple(markers)  # for a script
    with pytest.raises(ss.StoreError, match=found):
        ss.combine_store(path)
    assert chunk_files(path) == files  # nothing deleted or rewritten
    for marker in markers:
        marker.unlink()
    caplog.clear()
    same(ss.classify_grid(**KW, store=path), reference)
    assert computed_chunks(caplog.text) == 3
    assert ss.store_status(path).complete and ss.store_status(path).damaged == ()
    same(ss.combine_store(path), reference)
