"""Orbit diagrams and periodicity maps on small synthetic Datasets (no jax needed); the
Datasets follow the output contract of ``classify_grid(..., indicators=("twin",
"maxima"))``."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from matplotlib.collections import PolyCollection
from test_plotting import _mesh_codes, plotting

MEANINGS = ["no_maxima", *(f"period_{p}" for p in range(1, 11)), "aperiodic_regular", "chaotic"]
FLAGS = {
    "flag_values": np.arange(len(MEANINGS), dtype=np.int8),
    "flag_meanings": " ".join(MEANINGS),
}


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def make_orbits(v0=(1.0, 2.0, 2.5, 3.0), t01=(30.0,), n_osc=2, size=4) -> xr.Dataset:
    """Point ``j`` of v0 has ``j + 1`` maxima per oscillator (value ``10 i + j``); the
    second point is chaotic, the last one failed (NaN, status 1)."""
    nv, nt = len(v0), len(t01)
    maxima = np.full((nv, nt, n_osc, size), np.nan)
    chaotic = np.zeros((nv, nt, n_osc), np.int8)
    periodicity = np.zeros((nv, nt, n_osc), np.int8)
    status = np.zeros((nv, nt), np.int8)
    for j in range(nv):
        for i in range(n_osc):
            maxima[j, :, i, : j + 1] = 10 * i + j
            periodicity[j, :, i] = 1 + (j % 3)
    chaotic[1] = 1
    periodicity[1] = MEANINGS.index("chaotic")
    status[-1] = 1
    maxima[-1] = np.nan
    periodicity[-1] = 0
    dims = ("v0", "T01")
    return xr.Dataset(
        {
            "maxima": ((*dims, "oscillator", "maximum"), maxima, {"long_name": "m", "units": "m"}),
            "chaotic": ((*dims, "oscillator"), chaotic, {"long_name": "c", "units": "1"}),
            "periodicity": ((*dims, "oscillator"), periodicity, {"long_name": "p", **FLAGS}),
            "status": (dims, status, {"long_name": "s", "units": "1"}),
        },
        coords={
            "v0": ("v0", np.asarray(v0, float), {"units": "m s-1", "long_name": "belt velocity"}),
            "T01": ("T01", np.asarray(t01, float), {"units": "N", "long_name": "T01"}),
            "T02": ((), 19.62, {"units": "N", "long_name": "T02"}),
            "oscillator": ("oscillator", np.arange(1, n_osc + 1)),
        },
    )


@pytest.mark.parametrize("osc", [1, 2])
def test_orbit_diagram_dots_and_colours(osc):
    ds = make_orbits()
    _, ax, artists = plotting.plot_orbit_diagram(ds, "v0", osc)
    regular = artists["regular"].get_offsets()
    chaotic = artists["chaotic"].get_offsets()
    # Points 1 and 3 regular (1 and 3 maxima), point 2 chaotic (2), point 4 failed.
    np.testing.assert_array_equal(np.sort(regular[:, 0]), [1.0, 2.5, 2.5, 2.5])
    np.testing.assert_array_equal(chaotic[:, 0], [2.0, 2.0])
    np.testing.assert_array_equal(chaotic[:, 1], [10 * (osc - 1) + 1] * 2)
    assert "x" + str(osc) in ax.get_ylabel() and "[m]" in ax.get_ylabel()
    assert "belt velocity" in ax.get_xlabel()
    assert "orbit diagram" in ax.get_title() and "T01 = 30" in ax.get_title()


def test_orbit_diagram_without_twin_and_errors():
    ds = make_orbits()
    _, _, artists = plotting.plot_orbit_diagram(ds.drop_vars("chaotic"), chaotic=False)
    assert artists["chaotic"] is None and len(artists["regular"].get_offsets()) == 6
    with pytest.raises(ValueError, match="chaotic"):
        plotting.plot_orbit_diagram(ds.drop_vars("chaotic"), chaotic=True)
    with pytest.raises(ValueError, match="maxima"):
        plotting.plot_orbit_diagram(ds.drop_vars("maxima"))
    with pytest.raises(ValueError, match="T01"):
        plotting.plot_orbit_diagram(make_orbits(t01=(10.0, 30.0)), "v0")
    with pytest.raises(ValueError, match="not a swept"):
        plotting.plot_orbit_diagram(ds, "k1")
    with pytest.raises(ValueError, match="oscillator"):
        plotting.plot_orbit_diagram(ds, "v0", 3)


def test_orbit_diagram_default_uses_chaotic_only_when_present():
    """``indicators="maxima"`` alone gives no ``chaotic``: the default call still draws."""
    ds = make_orbits(n_osc=1).drop_vars("chaotic")
    _, _, artists = plotting.plot_orbit_diagram(ds)
    assert artists["chaotic"] is None
    # every finite maximum of the ok points: 1, 2 and 3 maxima at v0 = 1, 2, 2.5
    got = sorted(map(tuple, artists["regular"].get_offsets().tolist()))
    assert got == [(1.0, 0.0), (2.0, 1.0), (2.0, 1.0), (2.5, 2.0), (2.5, 2.0), (2.5, 2.0)]
    assert artists["regular"].get_label() == "maxima"
    # with ``chaotic`` present the default colours by the twin test, as chaotic=True does
    _, _, coloured = plotting.plot_orbit_diagram(make_orbits(n_osc=1))
    np.testing.assert_array_equal(coloured["chaotic"].get_offsets()[:, 0], [2.0, 2.0])


@pytest.mark.parametrize("chaotic", [None, False])
def test_orbit_diagram_marks_failed_points_on_the_full_axis(chaotic):
    """The failed last point (v0 = 3) keeps its place: a hatched band over its cell, the
    x axis over the cells of all 4 points, a legend entry; its maxima draw no dots."""
    ds = make_orbits()
    ds["maxima"][-1, :, :, 0] = 99.0  # a failed point's maxima are not to be trusted
    ds = ds.isel(v0=[2, 3, 0, 1])  # unsorted on purpose
    _, ax, artists = plotting.plot_orbit_diagram(ds, chaotic=chaotic)
    # cells of v0 = 1, 2, 2.5, 3: edges at the midpoints, half a spacing beyond the ends
    np.testing.assert_allclose(ax.get_xlim(), (0.5, 3.25))
    bands = artists["failed"]
    assert isinstance(bands, PolyCollection) and len(bands.get_paths()) == 1
    verts = bands.get_paths()[0].vertices
    np.testing.assert_allclose([verts[:, 0].min(), verts[:, 0].max()], [2.75, 3.25])
    np.testing.assert_allclose([verts[:, 1].min(), verts[:, 1].max()], [0.0, 1.0])  # full height
    r, g, b, _ = bands.get_facecolor()[0]
    assert bands.get_hatch() and r == g == b and r > 0.7  # light grey and hatched
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "failed (status != 0) (1)" in labels
    dots = [artists["regular"]] + ([artists["chaotic"]] if artists["chaotic"] else [])
    xs = np.concatenate([d.get_offsets()[:, 0] for d in dots])
    assert 3.0 not in xs and not np.any(np.concatenate([d.get_offsets()[:, 1] for d in dots]) == 99)
    # nothing failed: no band
    ok = make_orbits().assign(status=lambda d: d.status * 0)
    assert plotting.plot_orbit_diagram(ok, chaotic=chaotic)[2]["failed"] is None


def test_periodicity_map_2d_codes_and_legend():
    ds = make_orbits(t01=(10.0, 20.0, 30.0))
    _, ax, artists = plotting.plot_periodicity_map(ds, 2)
    labels = [label for _, label, _ in artists["categories"]]
    # Only the categories present, periods in order, then chaotic and failed.
    assert labels == ["no maxima", "period 1", "period 3", "chaotic", "failed (status != 0)"]
    codes = _mesh_codes(artists["mesh"])  # (T01, v0)
    assert codes.shape == (3, 4)
    np.testing.assert_array_equal(codes[:, 0], 1)  # period 1
    np.testing.assert_array_equal(codes[:, 1], 3)  # chaotic
    np.testing.assert_array_equal(codes[:, 2], 2)  # period 3
    np.testing.assert_array_equal(codes[:, 3], 4)  # failed
    assert "oscillator 2: periodicity" in ax.get_title()


def test_periodicity_strips_for_a_line():
    ds = make_orbits(n_osc=3)
    _, _, artists = plotting.plot_periodicity_map(ds)
    assert _mesh_codes(artists["mesh"]).shape == (3, 4)
    assert artists["oscillators"] == [1, 2, 3]
    _, _, one = plotting.plot_periodicity_map(ds, 2)
    assert _mesh_codes(one["mesh"]).shape == (1, 4)
    # A chosen order; of five, the first four by default with a warning (every strip
    # plot does so: a 50-block chain drew 50 strips here).
    _, _, two = plotting.plot_periodicity_map(ds, [3, 1])
    assert two["oscillators"] == [3, 1]
    np.testing.assert_array_equal(_mesh_codes(two["mesh"]), _mesh_codes(artists["mesh"])[[2, 0]])
    with pytest.warns(UserWarning, match=r"first 4 of 5 .*oscillator=\[2, 3, 4, 5\]"):
        _, _, five = plotting.plot_periodicity_map(make_orbits(n_osc=5))
    assert five["oscillators"] == [1, 2, 3, 4]
