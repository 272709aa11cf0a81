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
        plotting.plot_orbit_diagram(ds.drop_vars("chaotic"))
    with pytest.raises(ValueError, match="maxima"):
        plotting.plot_orbit_diagram(ds.drop_vars("maxima"))
    with pytest.raises(ValueError, match="T01"):
        plotting.plot_orbit_diagram(make_orbits(t01=(10.0, 30.0)), "v0")
    with pytest.raises(ValueError, match="not a swept"):
        plotting.plot_orbit_diagram(ds, "k1")
    with pytest.raises(ValueError, match="oscillator"):
        plotting.plot_orbit_diagram(ds, "v0", 3)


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
