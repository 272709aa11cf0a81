"""``classify_points``: parameter points given one by one (zipped, not crossed).

A point's results are a grid's through it, bit for bit; the grid's are checked against
the exact event-driven solution elsewhere, and here a chain's regular point is checked
against it directly."""

import logging

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from _datasets import computed_chunks, same

import stickslip_jax as ss
from stickslip_jax import models, plotting, testing as T


def test_points_are_the_grids_results_bit_for_bit():
    # Out of order, one point repeated, chaotic and regular points (Figs. 7 and 9).
    v0 = np.array([2.5, 1.0, 3.0, 1.0, 2.5])
    T01 = np.array([30.0, 30.0, 10.0, 30.0, 10.0])
    ds = ss.classify_points(v0=v0, T01=T01, T02=19.62)
    grid = ss.classify_grid(v0=np.array([1.0, 2.5, 3.0]), T01=np.array([10.0, 30.0]), T02=19.62)
    assert dict(ds.sizes) == {"point": 5, "oscillator": 2}
    np.testing.assert_array_equal(ds.v0.values, v0)
    np.testing.assert_array_equal(ds.T01.values, T01)
    for k in range(v0.size):
        ours, want = ds.isel(point=k), grid.sel(v0=v0[k], T01=T01[k])
        for name in grid.data_vars:
            np.testing.assert_array_equal(ours[name].values, want[name].values, err_msg=name)
    # The paper's Fig. 7 point chaotic, Fig. 9's regular (tests/test_chaos.py, exact).
    chaotic = ds.chaotic.sel(oscillator=1).values
    assert chaotic[1] == chaotic[3] == 1 and chaotic[0] == 0
    # The summary figure draws a marker per point (tests/test_plotting_points.py).
    figure = plotting.plot_classification(ds)
    markers = figure.artists["chaos1"]["points"].get_offsets()
    np.testing.assert_array_equal(markers, np.c_[v0, T01])
    plt.close(figure.fig)


def test_a_single_mass_at_points_is_its_grid():
    """One mass (Coulomb friction), two parameters zipped: each point as the grid's."""
    mass = models.SingleMassBelt(friction=models.Coulomb(static=1.0, kinetic=0.4))
    v0, k = np.array([0.3, 0.1, 0.3]), np.array([2.0, 1.0, 1.0])
    ds = ss.classify_points(mass, v0=v0, k=k, t_end=60.0, t_transient=30.0)
    grid = ss.classify_grid(
        mass, v0=np.array([0.1, 0.3]), k=np.array([1.0, 2.0]), t_end=60.0, t_transient=30.0
    )
    assert dict(ds.sizes) == {"point": 3, "oscillator": 1}
    for j in range(v0.size):
        ours, want = ds.isel(point=j), grid.sel(v0=v0[j], k=k[j])
        for name in grid.data_vars:
            np.testing.assert_array_equal(ours[name].values, want[name].values, err_msg=name)


def test_a_chains_points_against_the_exact_solution():
    """Two parameters of a 3-block chain varied together; a regular point's amplitudes
    within the README's 1e-4 of the exact solution, the chaotic point (tests/test_systems.py,
    exact) chaotic."""
    chain = models.SpringBlockChain(3, friction=models.InverseVelocity(static=1.0, delta=1.0))
    ds = ss.classify_points(chain, v0=np.array([1.2, 0.2]), k_c=np.array([1.2, 1.0]))
    assert (ds.status == 0).all()
    regular = T.reference_indicators(models.with_parameters(chain, {"v0": 1.2, "k_c": 1.2}))
    assert not regular["chaotic"].any()
    np.testing.assert_allclose(ds.amplitude.isel(point=0).values, regular["A"], rtol=1e-4)
    np.testing.assert_array_equal(ds.stick_count.isel(point=0).values, regular["stick_count"])
    assert not ds.chaotic.isel(point=0).any() and ds.chaotic.isel(point=1).all()


def test_the_dataset_layout():
    ds = ss.classify_points(v0=np.array([1.0, 2.5]), T01=30.0, indicators=("twin", "maxima"))
    assert ds.point.dims == ("point",) and ds.point.values.tolist() == [0, 1]
    assert ds.v0.dims == ("point",) and ds.T01.dims == ()
    assert ds.maxima.dims == ("point", "oscillator", "maximum")
    for name in ("point", "v0", "T01"):
        assert {"long_name", "units"} <= set(ds[name].attrs), name
    for name in ds.data_vars:
        assert {"long_name", "units"} <= set(ds[name].attrs), name
    assert ds.attrs["layout"] == "points" and ds.attrs["swept"] == "v0"
    assert ds.attrs["title"] == "stickslip_jax classify_points"


def test_netcdf_round_trip(tmp_path):
    """Every attribute netCDF-safe: the Dataset writes and reads back."""
    ds = ss.classify_points(v0=np.array([1.0, 2.5]), T01=np.array([30.0, 29.0]))
    ds.to_netcdf(tmp_path / "points.nc")
    back = xr.open_dataset(tmp_path / "points.nc")
    np.testing.assert_array_equal(back.amplitude.values, ds.amplitude.values)
    np.testing.assert_array_equal(back.T01.values, ds.T01.values)


def test_no_recompilation_across_point_counts(passes_traced_once):
    """Three point sets of 3, 5 and 6 points in chunks of 6, other values and another
    varied parameter, and a grid in the same chunks: each pass traced at most once
    (point sets and grids share their programs)."""
    kw = {"chunk_size": 6, "T02": 19.62}
    ss.classify_points(v0=np.array([1.0, 2.0, 3.0]), T01=np.array([10.0, 20.0, 25.0]), **kw)
    ss.classify_points(v0=np.linspace(1.0, 3.0, 5), T01=30.0, **kw)
    ss.classify_points(k2=np.linspace(5.0, 8.0, 6), v0=1.5, T01=30.0, **kw)
    ss.classify_grid(v0=np.array([1.0, 2.0]), T01=np.array([10.0, 20.0, 25.0]), **kw)


def test_arguments_are_checked():
    with pytest.raises(ValueError, match=r"one length, got \{'v0': 2, 'T01': 3\}"):
        ss.classify_points(v0=np.array([1.0, 2.0]), T01=np.array([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="unknown keyword argument"):
        ss.classify_points(v1=np.array([1.0]))
    with pytest.raises(ValueError, match="`v0` is empty"):
        ss.classify_points(v0=np.array([]))
    with pytest.raises(ValueError, match="scalar or a 1-D array"):
        ss.classify_points(v0=np.ones((2, 2)))
    with pytest.raises(ValueError, match="give `store=` as well"):
        ss.classify_points(v0=np.array([1.0]), process_index=0, process_count=2)
    with pytest.raises(ValueError, match="Zarr store"):
        ss.classify_points(v0=np.array([1.0]), client=object())
    with pytest.raises(ValueError, match="must be True or False"):
        ss.classify_points(v0=np.array([1.0]), progress="yes")


#: Points in chunks of 6 (as the trace test above: the same programs).
STORE_KW = {"chunk_size": 6, "T02": 19.62}


def _sample() -> tuple[np.ndarray, np.ndarray]:
    """13 points (3 chunks of at most 6) of the paper's section, one repeated."""
    rng = np.random.default_rng(2005)
    v0 = np.round(rng.uniform(0.5, 3.5, 13), 2)
    T01 = np.round(rng.uniform(5.0, 40.0, 13), 1)
    v0[7], T01[7] = v0[2], T01[2]
    return v0, T01


@pytest.mark.parametrize("kind", ["folder", "zarr"])
def test_a_store_of_points_resumes_and_refuses_other_points(tmp_path, caplog, kind):
    """A store of points (a netCDF folder or Zarr): split between two processes, then
    completed by a plain call that computes only the missing chunk, it holds the call
    without a store's Dataset bit for bit, and so does the store read alone
    (``combine_store``). The points are part of its configuration: the same values in
    another order, or a grid, are refused."""
    caplog.set_level(logging.INFO, logger="stickslip_jax")
    v0, T01 = _sample()
    plain = ss.classify_points(v0=v0, T01=T01, **STORE_KW)
    path = tmp_path / ("points.zarr" if kind == "zarr" else "points")
    with pytest.raises(
        ss.StoreIncompleteError, match=r"other processes.*call classify_points with process_count=1"
    ):
        ss.classify_points(
            v0=v0, T01=T01, store=path, process_index=0, process_count=2, wait=0, **STORE_KW
        )
    assert ss.store_status(path).missing == (1,)
    caplog.clear()
    same(ss.classify_points(v0=v0, T01=T01, store=path, **STORE_KW), plain)
    assert computed_chunks(caplog.text) == 1
    caplog.clear()
    same(ss.classify_points(v0=v0, T01=T01, store=path, **STORE_KW), plain)
    assert computed_chunks(caplog.text) == 0
    same(ss.combine_store(path), plain)
    if kind == "zarr":  # laid out as the Dataset: the point dimension, v0 along it
        with xr.open_zarr(path) as lazy:
            assert lazy.amplitude.dims == ("point", "oscillator")
            assert lazy.v0.dims == ("point",) and lazy.point.dtype == np.int64
            np.testing.assert_array_equal(lazy.v0.values, v0)
            np.testing.assert_array_equal(lazy.amplitude.values, plain.amplitude.values)
    with pytest.raises(ss.StoreError, match=r"grid\.points\.sha256"):
        ss.classify_points(v0=v0[::-1], T01=T01[::-1], store=path, **STORE_KW)
    with pytest.raises(ss.StoreError, match="different configuration"):
        ss.classify_grid(v0=np.arange(1.0, 14.0), T01=30.0, store=path, **STORE_KW)
    same(ss.combine_store(path), plain)  # untouched
    # The configuration names the points by a digest (it stays small whatever their
    # number: every process and Dask task reads it); the values are the Zarr store's
    # coordinates or a file beside the folder's manifest, checked when read.
    if kind == "zarr":
        config = ss.io.ZarrStore.read_config(path)
    else:
        config = ss.io.ChunkStore.read_manifest(path)["config"]
    recorded = config["grid"]["points"]
    assert recorded["names"] == ["v0", "T01"] and recorded["n"] == 13
    assert len(recorded["sha256"]) == 64 and "values" not in recorded
    if kind == "zarr":
        import zarr

        zarr.open_group(path, mode="r+", zarr_format=2)["v0"][3] = 9.0
    else:
        with np.load(path / "points.npz") as stored:
            np.testing.assert_array_equal(stored["v0"], v0)
            np.testing.assert_array_equal(stored["T01"], T01)
        np.savez(path / "points.npz", v0=v0 + 1.0, T01=T01)
    with pytest.raises(ss.StoreDamageError, match=r"not (its|the store's) points"):
        ss.combine_store(path)
    if kind == "folder":  # the repair the error names: delete the file, call again
        (path / "points.npz").unlink()
        same(ss.classify_points(v0=v0, T01=T01, store=path, **STORE_KW), plain)
        same(ss.combine_store(path), plain)


def test_a_store_of_points_is_checked_chunk_by_chunk(tmp_path):
    """A chunk file of a netCDF-folder store of points records the points' parameter
    values; when the store is resumed, one whose values are not the store's is refused,
    not used."""
    v0, T01 = _sample()
    path = tmp_path / "points"
    ss.classify_points(v0=v0, T01=T01, store=path, **STORE_KW)
    chunk = sorted(path.glob("chunk-*.nc"))[0]
    with xr.open_dataset(chunk) as ds:
        np.testing.assert_array_equal(ds.v0.values, v0[:6])
        np.testing.assert_array_equal(ds.T01.values, T01[:6])
        edited = ds.load()
    edited["v0"] = edited.v0 + 1.0
    chunk.unlink()
    edited.to_netcdf(chunk)
    with pytest.raises(ss.StoreError, match="'v0' values are not the grid's"):
        ss.classify_points(v0=v0, T01=T01, store=path, **STORE_KW)
