"""The maps of points given one by one (``classify_points``: dimension ``point``, the
varied parameters as coordinates along it), on synthetic Datasets (no jax needed).

The points are a synthetic grid's cells, shuffled: each marker must carry the category
of the grid's cell at its ``(x, y)``, and a sample of one varied parameter must draw the
grid's strips."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
from test_plotting import _mesh_codes, _with_probability, make_grid, plotting
from test_plotting_orbit import make_orbits


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def as_points(grid, seed: int = 3):
    """The grid's cells as points in a shuffled order (``classify_points``' layout)."""
    swept = [d for d in ("v0", "T01", "T02") if d in grid.dims]
    stacked = grid.stack(point=swept).reset_index("point")
    stacked = stacked.assign_coords(point=np.arange(stacked.sizes["point"]))
    order = np.random.default_rng(seed).permutation(stacked.sizes["point"])
    return stacked.isel(point=order).assign_coords(point=np.arange(order.size))


def _faces(collection) -> list[tuple]:
    return [tuple(np.round(c, 6)) for c in collection.get_facecolors()]


def _category_colours(artists) -> dict[int, tuple]:
    return {k: tuple(np.round(rgba, 6)) for k, _, rgba in artists["categories"]}


@pytest.mark.parametrize("oscillator", [1, 2])
def test_chaos_map_of_points_colours_each_point_by_its_cell(oscillator):
    grid = make_grid()
    pts = as_points(grid)
    _, ax, artists = plotting.plot_chaos_map(pts, oscillator, x="v0", y="T01")
    assert artists["mesh"] is None
    colour = _category_colours(artists)
    offsets = artists["points"].get_offsets()
    assert len(offsets) == pts.sizes["point"]
    for (v0, t01), face in zip(offsets, _faces(artists["points"]), strict=True):
        cell = grid.sel(v0=v0, T01=t01, oscillator=oscillator)
        code = 2 if int(cell.status) != 0 else int(cell.chaotic)
        assert face == colour[code], (v0, t01)
    # Failed points crossed, counted once in the legend; the axes named by the Dataset.
    failed = pts.where(pts.status != 0, drop=True)
    got = sorted(map(tuple, artists["failed"].get_offsets().tolist()))
    assert got == sorted(zip(failed.v0.values, failed.T01.values, strict=True))
    labels = [h.get_label() for h in artists["legend_handles"]]
    assert f"failed (status != 0) ({failed.sizes['point']})" in labels
    assert ax.get_xlabel().startswith("belt velocity") and "T01" in ax.get_ylabel()
    assert "T02 = 19.62" in ax.get_title()
    # x and y inferred from the two varied parameters, v0 first.
    _, ax2, _ = plotting.plot_chaos_map(pts, oscillator)
    assert ax2.get_xlabel() == ax.get_xlabel() and ax2.get_ylabel() == ax.get_ylabel()


def test_stick_class_map_of_points_and_its_crosses():
    grid = make_grid()
    pts = as_points(grid)
    _, _, artists = plotting.plot_stick_class_map(pts, 1)
    colour = _category_colours(artists)
    offsets = artists["points"].get_offsets()
    for (v0, t01), face in zip(offsets, _faces(artists["points"]), strict=True):
        cell = grid.sel(v0=v0, T01=t01, oscillator=1)
        code = 5 if int(cell.status) != 0 else int(cell.stick_class)
        assert face == colour[code]
    one = grid.sel(oscillator=1)
    marked = one.where((one.stick_class == 1) & (one.brief_stick == 1) & (one.status == 0))
    jj, ii = np.nonzero(np.isfinite(marked.amplitude.transpose("T01", "v0").values))
    want = sorted(zip(one.v0.values[ii], one.T01.values[jj], strict=True))
    assert sorted(map(tuple, artists["crosses"].get_offsets().tolist())) == want and want


def test_congruence_and_periodicity_maps_of_points():
    grid = make_grid()
    _, _, artists = plotting.plot_chaos_congruence(as_points(grid))
    colour = _category_colours(artists)
    offsets = artists["points"].get_offsets()
    for (v0, t01), face in zip(offsets, _faces(artists["points"]), strict=True):
        cell = grid.sel(v0=v0, T01=t01)
        chaotic = cell.chaotic.values != 0
        code = 4 if int(cell.status) != 0 else int(chaotic[0]) + 2 * int(chaotic[1])
        assert face == colour[code]
    orbits = make_orbits(v0=(1.0, 2.0, 3.0), t01=(10.0, 30.0))
    _, _, art = plotting.plot_periodicity_map(as_points(orbits), 1, x="v0", y="T01")
    assert len(art["points"].get_offsets()) == 6


def test_probability_map_of_points():
    grid = _with_probability(make_grid())
    pts = as_points(grid)
    _, _, artists = plotting.plot_chaos_probability_map(pts, 1, x="v0", y="T01")
    one = pts.sel(oscillator=1)
    want = np.where(one.status != 0, np.nan, one.chaos_probability.values)
    np.testing.assert_array_equal(np.ma.filled(artists["mesh"].get_array(), np.nan), want)
    np.testing.assert_array_equal(artists["mesh"].get_offsets(), np.c_[one.v0, one.T01])
    uncertain = one.where((one.chaos_verdict == 1) & (one.status == 0), drop=True)
    got = sorted(map(tuple, artists["uncertain"].get_offsets().tolist()))
    assert got == sorted(zip(uncertain.v0.values, uncertain.T01.values, strict=True)) and got


def test_a_sample_of_one_parameter_is_drawn_as_the_grids_strips():
    """Points of one varied parameter (here after selecting one line of a 2-parameter
    sample, which leaves T01 constant along `point`): the strips of the grid's line."""
    grid = make_grid()
    line = as_points(grid).where(lambda d: d.T01 == 20.0, drop=True)
    want = grid.sel(T01=20.0)
    res = plotting.plot_classification(line)
    ref = plotting.plot_classification(want)
    for kind in ("chaos", "stick"):
        np.testing.assert_array_equal(
            _mesh_codes(res.artists[kind]["mesh"]), _mesh_codes(ref.artists[kind]["mesh"])
        )
    assert "T01 = 20" in res.ax[0, 0].get_title()
    _, _, strips = plotting.plot_chaos_strips(line)
    assert strips["mesh"].get_array().shape == (2, grid.sizes["v0"])


def test_orbit_diagram_of_points():
    orbits = make_orbits(v0=(1.0, 2.0, 2.5, 3.0))
    pts = as_points(orbits)
    got = plotting.plot_orbit_diagram(pts).artists
    want = plotting.plot_orbit_diagram(orbits).artists
    for name in ("regular", "chaotic"):
        np.testing.assert_array_equal(got[name].get_offsets(), want[name].get_offsets())
    with pytest.raises(ValueError, match=r"varies \['v0', 'T01'\] along `point`"):
        plotting.plot_orbit_diagram(as_points(make_orbits(t01=(10.0, 30.0))))


def test_maps_of_points_refuse_what_they_cannot_draw():
    pts = as_points(make_grid())
    with pytest.raises(ValueError, match=r"x='m1' is not a parameter varied along `point`"):
        plotting.plot_chaos_map(pts, x="m1", y="T01")
    line = pts.where(pts.T01 == 20.0, drop=True)
    with pytest.raises(ValueError, match=r"cannot infer y.*plot_chaos_strips"):
        plotting.plot_chaos_map(line)
    with pytest.raises(ValueError, match="distinct values of 'v0'"):
        repeated = line.isel(point=[0, 0, 1])
        plotting.plot_chaos_strips(repeated)
