"""Tests of ``stickslip_jax.plotting`` on small synthetic Datasets (no jax needed).

The plotting package is loaded straight from its directory so that these tests neither
import jax nor the package ``__init__`` of ``stickslip_jax`` (which pulls in the
simulator).  The Datasets follow the output contracts of ``classify_grid`` and
``simulate``, with any number of oscillators.
"""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import xarray as xr
from matplotlib.axes import Axes
from matplotlib.collections import PathCollection, PolyCollection, QuadMesh

PLOTTING_DIR = Path(__file__).resolve().parents[1] / "stickslip_jax" / "plotting"


def _load_plotting():
    name = "_stickslip_jax_plotting_standalone"
    spec = importlib.util.spec_from_file_location(
        name, PLOTTING_DIR / "__init__.py", submodule_search_locations=[str(PLOTTING_DIR)]
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


plotting = _load_plotting()

STATUS_MEANINGS = "ok max_steps_reached nonfinite escaped solver_error"
STICK_MEANINGS = "slip_slip stick_lt_0.5 stick_0.5_to_2 stick_2_to_5 stick_gt_5"


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


# ---------------------------------------------------------------------------------------
# synthetic Datasets
# ---------------------------------------------------------------------------------------


def _coord(name: str, values) -> xr.DataArray:
    attrs = {
        "v0": {"units": "m s-1", "long_name": "belt velocity"},
        "T01": {"units": "N", "long_name": "maximum static friction force of mass 1"},
        "T02": {"units": "N", "long_name": "maximum static friction force of mass 2"},
    }[name]
    values = np.asarray(values, dtype=float)
    if values.ndim == 0:
        return xr.DataArray(values, attrs=attrs)
    return xr.DataArray(values, dims=(name,), attrs=attrs)


def make_grid(
    v0=(0.5, 1.0, 1.5, 2.5, 3.0),
    T01=(10.0, 20.0, 29.43, 40.0),
    T02=19.62,
    seed: int = 0,
    n_osc: int = 2,
) -> xr.Dataset:
    """``classify_grid``-like Dataset over (v0, T01[, T02]) with a few failed points.

    ``n_osc`` oscillators labelled ``1..n_osc`` (the data of the default 2 do not depend
    on it); a scalar ``v0`` / ``T01`` / ``T02`` is a section coordinate, not swept.
    """
    rng = np.random.default_rng(seed)
    coords = {"v0": _coord("v0", v0), "T01": _coord("T01", T01), "T02": _coord("T02", T02)}
    swept = [n for n in ("v0", "T01", "T02") if coords[n].ndim == 1]
    shape = tuple(coords[n].size for n in swept)
    coords["oscillator"] = xr.DataArray(np.arange(1, n_osc + 1), dims=("oscillator",))
    coords["m1"] = xr.DataArray(4.0, attrs={"units": "kg", "long_name": "mass 1"})
    dims = (*swept, "oscillator")
    full = (*shape, n_osc)

    chaotic = rng.integers(0, 2, size=full).astype(np.int8)
    stick_class = rng.integers(0, 5, size=full).astype(np.int8)
    brief = rng.integers(0, 2, size=full).astype(np.int8)
    brief[..., 0].flat[:3] = 1  # guarantee some crosses on oscillator 1 ...
    stick_class[..., 0].flat[:3] = 1
    status = np.zeros(shape, dtype=np.int8)
    bad = [1, min(5, status.size - 1)]
    status.flat[bad] = [1, 3]  # ... and failed points, flagged chaotic / class 1 / brief
    chaotic.reshape(-1, n_osc)[bad] = 1
    stick_class.reshape(-1, n_osc)[bad] = 1
    brief.reshape(-1, n_osc)[bad] = 1

    def var(values, dims_, units, long_name, **extra):
        return xr.DataArray(
            values, dims=dims_, attrs={"units": units, "long_name": long_name, **extra}
        )

    ds = xr.Dataset(
        {
            "amplitude": var(rng.uniform(0.5, 3, full), dims, "m", "vibration amplitude"),
            "divergence": var(rng.uniform(0, 1, full), dims, "1", "maximum divergence"),
            "chaotic": var(
                chaotic,
                dims,
                "1",
                "chaotic vibration",
                flag_values=np.array([0, 1]),
                flag_meanings="regular chaotic",
            ),
            "max_stick_time": var(rng.uniform(0, 8, full), dims, "s", "maximum stick time"),
            "stick_count": var(
                rng.integers(0, 9, full).astype(np.int32), dims, "1", "number of sticks"
            ),
            "stick_fraction": var(rng.uniform(0, 1, full), dims, "1", "stick fraction"),
            "stick_class": var(
                stick_class,
                dims,
                "1",
                "stick class",
                flag_values=np.arange(5),
                flag_meanings=STICK_MEANINGS,
            ),
            "brief_stick": var(
                brief,
                dims,
                "1",
                "brief stick (condition 5)",
                flag_values=np.array([0, 1]),
                flag_meanings="false true",
            ),
            "hyperchaotic": var(
                chaotic.all(axis=-1).astype(np.int8), tuple(swept), "1", "hyperchaotic"
            ),
            "status": var(
                status,
                tuple(swept),
                "1",
                "integration status",
                flag_values=np.arange(5),
                flag_meanings=STATUS_MEANINGS,
            ),
            "n_steps": var(rng.integers(100, 1000, shape), tuple(swept), "1", "solver steps"),
        },
        coords=coords,
    )
    return ds


def _stick_slip_cycle(t, v0, x_a, x_b, omega):
    """Closed stick-slip orbit: stick at x' = v0 from x_a to x_b, harmonic slip back."""
    c = 0.5 * (x_a + x_b)
    radius = np.hypot(0.5 * (x_b - x_a), v0 / omega)
    theta_b = -np.arcsin(v0 / (radius * omega))
    t_stick = (x_b - x_a) / v0
    period = t_stick + (np.pi - 2 * theta_b) / omega
    tau = np.mod(t, period)
    stuck = tau < t_stick
    theta = theta_b + omega * (tau - t_stick)
    x = np.where(stuck, x_a + v0 * tau, c + radius * np.cos(theta))
    v = np.where(stuck, v0, -radius * omega * np.sin(theta))
    return x, v, stuck


def make_trajectory(v0=1.0, t_end=120.0, dt=0.02, t_transient=60.0, as_attr=False, n_osc=2):
    """``simulate``-like Dataset of one stick-slip trajectory per oscillator (``1..n_osc``)."""
    t = np.arange(0.0, t_end, dt)
    shapes = [(-0.8, 0.9, 1.7), (-0.3, 1.6, 1.3)]
    shapes += [(-0.5 - 0.1 * k, 1.0 + 0.2 * k, 1.5 + 0.1 * k) for k in range(2, n_osc)]
    x, w, s = zip(*(_stick_slip_cycle(t, v0, *shape) for shape in shapes[:n_osc]), strict=True)
    decay = 0.5 * np.exp(-t / 8.0)
    sign = np.where(np.arange(n_osc) % 2 == 0, 1.0, -1.0)[:, None]
    ds = xr.Dataset(
        {
            "position": (
                ("oscillator", "time"),
                np.stack(x) + sign * decay,
                {"units": "m", "long_name": "position"},
            ),
            "velocity": (
                ("oscillator", "time"),
                np.stack(w),
                {"units": "m s-1", "long_name": "velocity"},
            ),
            "stuck": (
                ("oscillator", "time"),
                np.stack(s).astype(np.int8),
                {
                    "units": "1",
                    "long_name": "stick state",
                    "flag_values": np.array([0, 1]),
                    "flag_meanings": "slipping stuck",
                },
            ),
        },
        coords={
            "oscillator": ("oscillator", np.arange(1, n_osc + 1)),
            "time": ("time", t, {"units": "s", "long_name": "time"}),
            "v0": ((), v0, {"units": "m s-1", "long_name": "belt velocity"}),
            "T01": ((), 30.0, {"units": "N"}),
            "T02": ((), 19.62, {"units": "N"}),
        },
    )
    if as_attr:
        ds.attrs["t_transient"] = t_transient
    else:
        ds = ds.assign_coords(t_transient=((), t_transient, {"units": "s"}))
    return ds


def _code(artists, label_start: str) -> int:
    (code,) = [k for k, label, _ in artists["categories"] if label.startswith(label_start)]
    return code


def _mesh_codes(mesh: QuadMesh) -> np.ndarray:
    arr = mesh.get_array()
    return np.ma.filled(arr.astype(float), np.nan)


# ---------------------------------------------------------------------------------------
# module hygiene
# ---------------------------------------------------------------------------------------


PUBLIC_NAMES = {
    "PlotResult",
    "plot_chaos_map",
    "plot_chaos_probability_map",
    "plot_chaos_congruence",
    "plot_chaos_strips",
    "plot_stick_class_map",
    "plot_stick_class_strips",
    "plot_classification",
    "plot_phase_portrait",
    "plot_time_series",
    "plot_orbit_diagram",
    "plot_periodicity_map",
}


def test_module_imports_no_jax_nor_package():
    """Every file of the package imports only matplotlib, numpy, xarray, the standard
    library and its sibling modules (relative imports); ``__init__`` only re-exports."""
    files = sorted(PLOTTING_DIR.glob("*.py"))
    siblings = {f.stem for f in files} - {"__init__"}
    assert {"_common", "_maps", "_strips", "_trajectories"} <= siblings
    assert not (PLOTTING_DIR.parent / "plotting.py").exists(), "stale plotting.py module"
    allowed = {"matplotlib", "numpy", "xarray"} | set(sys.stdlib_module_names)
    for path in files:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.level:
                assert node.level == 1 and node.module in siblings, (path.name, node.module)
                continue
            if isinstance(node, ast.Import):
                names = {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                names = {node.module.split(".")[0]}
            else:
                continue
            assert names <= allowed, f"{path.name} imports {names - allowed}"
        assert len(path.read_text().splitlines()) <= 400, f"{path.name} is too long"
    init = ast.parse((PLOTTING_DIR / "__init__.py").read_text())
    assert not [n for n in init.body if isinstance(n, ast.FunctionDef | ast.ClassDef)]
    assert set(plotting.__all__) == PUBLIC_NAMES
    for name in PUBLIC_NAMES:
        assert getattr(plotting, name).__module__.startswith(plotting.__name__ + "._")


def test_standalone_import_loads_no_jax():
    code = (
        "import importlib.util, sys\n"
        f"d = {str(PLOTTING_DIR)!r}\n"
        "spec = importlib.util.spec_from_file_location(\n"
        "    'p', d + '/__init__.py', submodule_search_locations=[d])\n"
        "m = importlib.util.module_from_spec(spec); sys.modules['p'] = m\n"
        "spec.loader.exec_module(m)\n"
        "bad = [k for k in sys.modules if k.split('.')[0] in ('jax', 'stickslip_jax')]\n"
        "assert not bad, bad\n"
        "print(sorted(m.__all__))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert "plot_classification" in out.stdout


# ---------------------------------------------------------------------------------------
# chaos maps (Figures 3-4)
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("oscillator", [1, 2])
def test_chaos_map_counts_and_failed(oscillator):
    ds = make_grid()
    fig, ax, artists = plotting.plot_chaos_map(ds, oscillator)
    assert isinstance(ax, Axes) and ax.figure is fig
    codes = _mesh_codes(artists["mesh"])
    chaotic = _code(artists, "chaotic")
    failed = _code(artists, "failed")
    ok = ds.status == 0
    sel = ds.chaotic.sel(oscillator=oscillator)
    assert (sel.where(~ok, 0) != 0).sum() > 0  # the data do flag failed points as chaotic
    assert np.sum(codes == chaotic) == int(sel.where(ok, 0).sum())
    assert np.sum(codes == failed) == int((~ok).sum()) == 2
    # the colour of the chaotic cells is the advertised chaotic colour and differs from others
    rgba = artists["mesh"].to_rgba(artists["mesh"].get_array())
    colours = {k: c for k, _, c in artists["categories"]}
    flat = rgba.reshape(-1, 4)
    assert np.sum(np.all(np.isclose(flat, colours[chaotic]), axis=1)) == np.sum(codes == chaotic)
    assert len({tuple(np.round(c, 3)) for c in colours.values()}) == len(colours)
    # failed cells are hatched
    poly = artists["failed"]
    assert isinstance(poly, PolyCollection) and len(poly.get_paths()) == 2 and poly.get_hatch()


def _with_probability(ds: xr.Dataset, n_twins: int = 8) -> xr.Dataset:
    """``ds`` plus the twin ensemble's ``chaos_probability`` and ``chaos_verdict``."""
    rng = np.random.default_rng(1)
    dims = ds.chaotic.dims
    p = rng.integers(0, n_twins + 1, ds.chaotic.shape) / n_twins
    p.reshape(-1, p.shape[-1])[0] = 0.5  # at least one uncertain cell per oscillator
    verdict = np.where(p <= 0.1, 0, np.where(p >= 0.9, 2, 1)).astype(np.int8)
    failed = (ds.status != 0).values[..., None]
    p = np.where(failed, np.nan, p)
    verdict = np.where(failed, 0, verdict)
    ds = ds.copy()
    ds["chaos_probability"] = (dims, p, {"long_name": "chaos probability", "units": "1"})
    ds["chaos_verdict"] = (
        dims,
        verdict,
        {
            "long_name": "verdict",
            "units": "1",
            "flag_values": np.arange(3, dtype=np.int8),
            "flag_meanings": "regular uncertain chaotic",
        },
    )
    return ds


@pytest.mark.parametrize("oscillator", [1, 2])
def test_chaos_probability_map(oscillator):
    ds = _with_probability(make_grid())
    fig, ax, artists = plotting.plot_chaos_probability_map(ds, oscillator)
    assert ax.figure is fig
    sel = ds.sel(oscillator=oscillator).transpose("T01", "v0")
    failed = (sel.status != 0).values
    np.testing.assert_array_equal(
        _mesh_codes(artists["mesh"]), np.where(failed, np.nan, sel.chaos_probability.values)
    )
    assert artists["mesh"].norm.vmin == 0 and artists["mesh"].norm.vmax == 1
    # circles exactly at the uncertain cells that did not fail
    want = sel.where((sel.chaos_verdict == 1) & (sel.status == 0))
    jj, ii = np.nonzero(np.isfinite(want.chaos_probability.values))
    expected = sorted(zip(sel.v0.values[ii], sel.T01.values[jj], strict=True))
    got = sorted(map(tuple, artists["uncertain"].get_offsets().tolist()))
    assert got == expected and len(got) >= 1
    poly = artists["failed"]
    assert isinstance(poly, PolyCollection) and len(poly.get_paths()) == 2
    assert "chaos probability" in ax.get_title()
    assert artists["colorbar"] is not None
    _, _, plain = plotting.plot_chaos_probability_map(
        ds.drop_vars("chaos_verdict"), oscillator, mark_uncertain=False, legend=False
    )
    assert plain["uncertain"] is None and plain["colorbar"] is None
    with pytest.raises(ValueError, match="chaos_verdict"):
        plotting.plot_chaos_probability_map(ds.drop_vars("chaos_verdict"), oscillator)
    with pytest.raises(ValueError, match="chaos_probability"):
        plotting.plot_chaos_probability_map(make_grid())


def test_chaos_probability_strips_of_a_1d_sweep():
    ds = _with_probability(make_grid(v0=V0_1D, T01=29.43, n_osc=3))
    fig, ax, art = plotting.plot_chaos_probability_map(ds)
    assert art["oscillators"] == [1, 2, 3]
    # one row per oscillator along the sorted v0, NaN where the integration failed
    sel = ds.sortby("v0")
    ok = (sel.status == 0).values
    expected = np.where(ok, sel.chaos_probability.transpose("oscillator", "v0").values, np.nan)
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), expected)
    coords = art["mesh"].get_coordinates()
    np.testing.assert_allclose(coords[0, :, 0], [0.125, 0.375, 0.75, 1.25, 1.75, 2.5, 3.5])
    assert _ytick_texts(ax) == ["oscillator 1", "oscillator 2", "oscillator 3"]
    ylo, yhi = ax.get_ylim()
    assert ylo > yhi  # first oscillator on top, as in plot_chaos_strips
    # circles at (v0, row) of the uncertain verdicts of the ok points
    expected_circles = sorted(
        (float(v), float(row))
        for row, osc in enumerate((1, 2, 3))
        for v, verdict, good in zip(
            sel.v0.values, sel.chaos_verdict.sel(oscillator=osc).values, ok, strict=True
        )
        if verdict == 1 and good
    )
    got = sorted(map(tuple, art["uncertain"].get_offsets().tolist()))
    assert got == expected_circles and len(got) >= 1
    poly = art["failed"]
    assert isinstance(poly, PolyCollection) and len(poly.get_paths()) == 3 * int((~ok).sum())
    assert art["colorbar"] is not None
    assert "chaos probability" in ax.get_title() and "T01 = 29.43 N" in ax.get_title()
    assert "oscillator" not in ax.get_title()  # the ticks name them
    fig.canvas.draw()
    # a chosen order, a single strip, the first 4 of 5 by default, as the strip plots do
    _, ax, art = plotting.plot_chaos_probability_map(ds, [3, 1])
    assert _ytick_texts(ax) == ["oscillator 3", "oscillator 1"]
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), expected[[2, 0]])
    _, ax, art = plotting.plot_chaos_probability_map(ds, 2, legend=False)
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), expected[[1]])
    assert "oscillator 2: chaos probability" in ax.get_title()
    five = _with_probability(make_grid(v0=V0_1D, T01=29.43, n_osc=5))
    with pytest.warns(UserWarning, match="first 4 of 5"):
        _, _, art = plotting.plot_chaos_probability_map(five)
    assert art["oscillators"] == [1, 2, 3, 4]
    with pytest.raises(ValueError, match=r"^oscillator=7 not available"):
        plotting.plot_chaos_probability_map(ds, 7)
    # a 2-D section still takes a single oscillator
    with pytest.raises(ValueError, match="must be a single oscillator"):
        plotting.plot_chaos_probability_map(_with_probability(make_grid()), [1, 2])


def test_chaos_map_image_and_edges():
    ds = make_grid(v0=(0.5, 1.0, 2.0), T01=(1.0, 2.0, 4.0, 8.0))  # non-uniform coordinates
    _, _, artists = plotting.plot_chaos_map(ds, 1, title="")
    codes = _mesh_codes(artists["mesh"])
    expected = ds.chaotic.sel(oscillator=1).where(ds.status == 0, 2).transpose("T01", "v0")
    np.testing.assert_array_equal(codes, expected.values)
    coords = artists["mesh"].get_coordinates()
    np.testing.assert_allclose(coords[0, :, 0], [0.25, 0.75, 1.5, 2.5])
    np.testing.assert_allclose(coords[:, 0, 1], [0.5, 1.5, 3.0, 6.0, 10.0])


def test_chaos_map_dim_order_and_transpose():
    ds = make_grid()
    ref = _mesh_codes(plotting.plot_chaos_map(ds)[2]["mesh"])
    permuted = ds.transpose("oscillator", "T01", "v0")
    np.testing.assert_array_equal(_mesh_codes(plotting.plot_chaos_map(permuted)[2]["mesh"]), ref)
    _, ax, art = plotting.plot_chaos_map(ds, x="T01", y="v0")
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), ref.T)
    assert "T01" in ax.get_xlabel() and "v0" in ax.get_ylabel()


def test_chaos_map_unsorted_coordinates_are_sorted():
    ds = make_grid()
    shuffled = ds.isel(v0=[3, 0, 4, 1, 2], T01=[2, 0, 3, 1])
    ref = _mesh_codes(plotting.plot_chaos_map(ds)[2]["mesh"])
    np.testing.assert_array_equal(_mesh_codes(plotting.plot_chaos_map(shuffled)[2]["mesh"]), ref)


def test_axis_labels_and_title():
    ds = make_grid()
    _, ax, _ = plotting.plot_chaos_map(ds, 2)
    assert ax.get_xlabel() == "belt velocity v0 [m s-1]"
    assert "maximum static friction force of mass 1" in ax.get_ylabel()
    assert ax.get_ylabel().endswith("T01 [N]")
    assert "oscillator 2" in ax.get_title() and "T02 = 19.62 N" in ax.get_title()


def test_size_one_dimension_and_squeezed_section():
    ds = make_grid(T01=(29.43,), T02=(19.62,))
    assert ds.sizes["T01"] == 1 and ds.sizes["T02"] == 1
    _, ax, art = plotting.plot_chaos_map(ds, y="T01")
    assert _mesh_codes(art["mesh"]).shape == (1, 5)
    ylo, yhi = ax.get_ylim()
    assert ylo < 29.43 < yhi
    assert "T02 = 19.62" in ax.get_title()


def test_three_dims_with_size_one_third_is_squeezed():
    ds = make_grid(T02=(19.62,))
    _, ax, art = plotting.plot_chaos_map(ds)  # y inferred as T01 (T02 has size 1)
    assert _mesh_codes(art["mesh"]).shape == (4, 5)
    assert "T01" in ax.get_ylabel() and "T02 = 19.62" in ax.get_title()


def test_missing_and_extra_dimensions_raise():
    ds = make_grid()
    with pytest.raises(ValueError, match="k2"):
        plotting.plot_chaos_map(ds, x="k2")
    with pytest.raises(ValueError, match="T02"):
        plotting.plot_chaos_map(ds, y="T02")  # T02 is a scalar coordinate here
    with pytest.raises(ValueError, match="x and y must differ"):
        plotting.plot_chaos_map(ds, x="v0", y="v0")
    ds3 = make_grid(T02=(15.0, 19.62, 34.0))
    with pytest.raises(ValueError, match="T02"):
        plotting.plot_chaos_map(ds3, y="T01")
    with pytest.raises(ValueError, match="cannot infer y"):
        plotting.plot_chaos_map(ds3)
    with pytest.raises(ValueError, match="only one swept dimension"):
        plotting.plot_chaos_map(ds.isel(T01=0, drop=True))
    with pytest.raises(ValueError, match="oscillator=3"):
        plotting.plot_chaos_map(ds, 3)
    with pytest.raises(ValueError, match="chaotic"):
        plotting.plot_chaos_map(ds.drop_vars("chaotic"))
    # after selecting the section, the 3-D sweep plots fine
    _, _, art = plotting.plot_chaos_map(ds3.sel(T02=19.62), y="T01")
    assert _mesh_codes(art["mesh"]).shape == (4, 5)


def test_map_of_a_1d_sweep_names_the_variable_and_the_strip_function():
    one_d = make_grid(v0=V0_1D, T01=29.43, n_osc=3)
    calls = {
        "chaotic": (plotting.plot_chaos_congruence, "plot_chaos_strips"),
        "chaotic ": (plotting.plot_chaos_map, "plot_chaos_strips"),
        "stick_class": (plotting.plot_stick_class_map, "plot_stick_class_strips"),
    }
    for var, (func, strips) in calls.items():
        with pytest.raises(ValueError) as err:
            func(one_d)
        msg = str(err.value)
        assert f"'{var.strip()}' has only one swept dimension ('v0')" in msg, msg
        assert strips in msg and "chaotic0" not in msg
    # the congruence map names the user's variable in the other grid errors too
    with pytest.raises(ValueError, match=r"^x='k2' is not a swept dimension of 'chaotic';"):
        plotting.plot_chaos_congruence(make_grid(), x="k2")
    with pytest.raises(ValueError, match=r"^y='T02' is not a swept dimension of 'chaotic' "):
        plotting.plot_chaos_congruence(make_grid(), y="T02")


def test_missing_cells_are_left_blank():
    ds = make_grid()
    wider = ds.reindex(v0=[*ds.v0.values, 3.5])  # NaN column: points never computed
    _, _, art = plotting.plot_chaos_map(wider)
    codes = _mesh_codes(art["mesh"])
    assert np.isnan(codes[:, -1]).all() and not np.isnan(codes[:, :-1]).any()
    np.testing.assert_array_equal(
        codes[:, :-1], _mesh_codes(plotting.plot_chaos_map(ds)[2]["mesh"])
    )


def test_chaos_congruence_categories():
    ds = make_grid()
    _, _, art = plotting.plot_chaos_congruence(ds)
    codes = _mesh_codes(art["mesh"])
    c1 = ds.chaotic.sel(oscillator=1).transpose("T01", "v0").values != 0
    c2 = ds.chaotic.sel(oscillator=2).transpose("T01", "v0").values != 0
    ok = ds.status.transpose("T01", "v0").values == 0
    assert np.sum(codes == _code(art, "both")) == np.sum(c1 & c2 & ok)
    assert np.sum(codes == _code(art, "only oscillator 1")) == np.sum(c1 & ~c2 & ok)
    assert np.sum(codes == _code(art, "only oscillator 2")) == np.sum(~c1 & c2 & ok)
    assert np.sum(codes == _code(art, "neither")) == np.sum(~c1 & ~c2 & ok)
    assert np.sum(codes == _code(art, "failed")) == np.sum(~ok)


# ---------------------------------------------------------------------------------------
# stick-class maps (Figures 5-6)
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("oscillator", [1, 2])
def test_stick_class_map_codes_and_crosses(oscillator):
    ds = make_grid(seed=3)
    _, ax, art = plotting.plot_stick_class_map(ds, oscillator)
    codes = _mesh_codes(art["mesh"])
    cls = ds.stick_class.sel(oscillator=oscillator).transpose("T01", "v0")
    ok = ds.status.transpose("T01", "v0") == 0
    failed = _code(art, "failed")
    np.testing.assert_array_equal(codes, cls.where(ok, failed).values)
    assert len(art["categories"]) == 6

    brief = ds.brief_stick.sel(oscillator=oscillator)
    marked = (ds.stick_class.sel(oscillator=oscillator) == 1) & (brief == 1) & (ds.status == 0)
    stacked = marked.stack(cell=("v0", "T01"))
    expected = {
        (v, t)
        for v, t, m in zip(stacked.v0.values, stacked.T01.values, stacked.values, strict=True)
        if m
    }
    crosses = art["crosses"]
    assert isinstance(crosses, PathCollection)
    got = {tuple(o) for o in np.asarray(crosses.get_offsets())}
    assert got == expected and len(expected) > 0
    assert len(crosses.get_offsets()) == len(expected)
    # the failed points flagged class 1 + brief carry no cross
    fail_cells = ds.status.where(ds.status != 0, drop=True)
    assert not {(float(v), float(t)) for v in fail_cells.v0 for t in fail_cells.T01} & got
    labels = [t.get_text() for t in art["legend"].get_texts()]
    assert any("(5)" in t and "0.5" in t for t in labels)
    assert ax.get_xlabel() == "belt velocity v0 [m s-1]"


def test_stick_class_map_without_brief():
    ds = make_grid()
    _, ax, art = plotting.plot_stick_class_map(ds.drop_vars("brief_stick"), show_brief=False)
    assert art["crosses"] is None
    assert not [c for c in ax.collections if isinstance(c, PathCollection)]
    with pytest.raises(ValueError, match="brief_stick"):
        plotting.plot_stick_class_map(ds.drop_vars("brief_stick"))


def test_plot_classification_layout():
    ds = make_grid()
    fig, axes, art = plotting.plot_classification(ds)
    assert axes.shape == (2, 2)
    for col, osc in enumerate((1, 2)):
        chaos = _mesh_codes(art[f"chaos{osc}"]["mesh"])
        assert np.sum(chaos == 1) == int(
            ds.chaotic.sel(oscillator=osc).where(ds.status == 0, 0).sum()
        )
        assert art[f"chaos{osc}"]["mesh"].axes is axes[0, col]
        assert art[f"stick{osc}"]["mesh"].axes is axes[1, col]
    fig.canvas.draw()  # layout and rendering work without warnings


# ---------------------------------------------------------------------------------------
# trajectories (Figures 7-13)
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("as_attr", [False, True])
def test_phase_portrait_both_oscillators(as_attr):
    traj = make_trajectory(v0=1.0, as_attr=as_attr)
    fig, axes, art = plotting.plot_phase_portrait(traj)
    assert len(axes) == 2 and set(art) == {1, 2}
    keep = traj.time.values >= 60.0
    for a, osc in zip(axes, (1, 2), strict=True):
        x = traj.position.sel(oscillator=osc).values[keep]
        v = traj.velocity.sel(oscillator=osc).values[keep]
        stuck = traj.stuck.sel(oscillator=osc).values[keep] == 1
        line = art[osc]["trajectory"]
        np.testing.assert_array_equal(line.get_xdata(), x)
        np.testing.assert_array_equal(line.get_ydata(), v)
        sx, sv = (
            np.asarray(art[osc]["stick"].get_xdata()),
            np.asarray(art[osc]["stick"].get_ydata()),
        )
        assert np.sum(np.isfinite(sx)) == stuck.sum() > 0
        np.testing.assert_array_equal(sx[np.isfinite(sx)], x[stuck])
        np.testing.assert_array_equal(sv[np.isfinite(sv)], v[stuck])
        assert np.all(np.isnan(sx[~stuck]))
        assert art[osc]["stick"].get_linewidth() > line.get_linewidth()
        assert art[osc]["stick"].get_color() != line.get_color()
        np.testing.assert_allclose(art[osc]["belt"].get_ydata(), [1.0, 1.0])
        assert a.get_xlabel() == f"position x{osc} [m]"
        assert a.get_ylabel() == f"velocity x{osc}' [m s-1]"
    fig.canvas.draw()


def test_phase_portrait_single_and_options():
    traj = make_trajectory(v0=1.5)
    fig, ax = plt.subplots()
    f2, ax2, art = plotting.plot_phase_portrait(
        traj, 2, ax=ax, t_min=-np.inf, highlight_stick=False, show_belt=False
    )
    assert f2 is fig and ax2 is ax and set(art) == {2}
    assert art[2]["stick"] is None and art[2]["belt"] is None
    assert len(art[2]["trajectory"].get_xdata()) == traj.sizes["time"]
    _, _, art = plotting.plot_phase_portrait(traj, 1, t_min=100.0)
    assert len(art[1]["trajectory"].get_xdata()) == int((traj.time >= 100.0).sum())
    with pytest.raises(ValueError, match="oscillator=5"):
        plotting.plot_phase_portrait(traj, 5)
    with pytest.raises(ValueError, match="2 Axes"):
        plotting.plot_phase_portrait(traj, ax=ax)


def test_phase_portrait_batch_dims():
    trajs = xr.concat([make_trajectory(v0=1.0), make_trajectory(v0=2.5)], dim="v0")
    with pytest.raises(ValueError, match="v0"):
        plotting.plot_phase_portrait(trajs)
    with pytest.raises(ValueError, match="v0"):
        plotting.plot_time_series(trajs)
    _, _, art = plotting.plot_phase_portrait(trajs.sel(v0=2.5))
    np.testing.assert_allclose(art[1]["belt"].get_ydata(), [2.5, 2.5])
    one = make_trajectory(v0=1.0).expand_dims(T01=[30.0])  # size-1 batch dim is fine
    plotting.plot_phase_portrait(one)
    with pytest.raises(ValueError, match="velocity"):
        plotting.plot_phase_portrait(make_trajectory().drop_vars("velocity"))


def test_time_series():
    traj = make_trajectory(v0=1.0)
    fig, ax, art = plotting.plot_time_series(traj, variable="velocity")
    np.testing.assert_array_equal(art[2].get_ydata(), traj.velocity.sel(oscillator=2).values)
    np.testing.assert_array_equal(art[1].get_xdata(), traj.time.values)
    assert ax.get_xlabel() == "time t [s]" and ax.get_ylabel() == "velocity [m s-1]"
    assert art["belt"] is not None and art["transient"] is not None
    _, _, art = plotting.plot_time_series(traj)
    assert art["belt"] is None
    with pytest.raises(ValueError, match="acceleration"):
        plotting.plot_time_series(traj, variable="acceleration")
    fig.canvas.draw()


def test_time_series_of_the_stuck_flag():
    traj = make_trajectory()
    traj["stuck"].attrs["long_name"] = "mass stuck to the belt"  # as simulate writes it
    _, ax, art = plotting.plot_time_series(traj, variable="stuck")
    assert ax.get_ylabel() == "mass stuck to the belt"  # no repeated name, no "[1]"
    np.testing.assert_array_equal(ax.get_yticks(), [0, 1])
    assert _ytick_texts(ax) == ["slipping", "stuck"]
    assert art[1].get_drawstyle() == "steps-post"
    # a name that is not a word of long_name is kept; units "1" of a non-flag are kept
    traj["stuck"].attrs["long_name"] = "stick state"
    assert plotting.plot_time_series(traj, variable="stuck")[1].get_ylabel() == "stick state stuck"
    traj["ratio"] = (
        traj["stuck"].dims,
        0.5 * traj["stuck"].values,
        {"long_name": "ratio", "units": "1"},
    )
    assert plotting.plot_time_series(traj, variable="ratio")[1].get_ylabel() == "ratio [1]"


# ---------------------------------------------------------------------------------------
# any number of oscillators
# ---------------------------------------------------------------------------------------

V0_1D = (2.0, 0.25, 0.5, 1.0, 3.0, 1.5)  # unsorted and non-uniform on purpose


def _expected_map(ds, var, osc, failed_code):
    """``var`` of ``osc`` on the (T01, v0) grid with failed cells set to ``failed_code``."""
    da = ds[var].sel(oscillator=osc)
    if var == "chaotic":
        da = (da != 0).astype(float)
    return da.where(ds.status == 0, failed_code).transpose("T01", "v0").values


def _expected_strips(ds, var, oscs, failed_code):
    """One row per oscillator of ``oscs`` along the sorted v0, failed cells coded."""
    da = ds[var].sel(oscillator=oscs).sortby("v0")
    if var == "chaotic":
        da = (da != 0).astype(float)
    return da.where(ds.status.sortby("v0") == 0, failed_code).transpose("oscillator", "v0").values


def _rgba_of_cells(artists):
    mesh = artists["mesh"]
    return mesh.to_rgba(mesh.get_array()).reshape(*_mesh_codes(mesh).shape, 4)


def _ytick_texts(ax):
    return [t.get_text() for t in ax.get_yticklabels()]


def test_make_grid_is_unchanged_for_two_oscillators():
    # the generalised builder keeps the data of the original two-oscillator tests
    ds = make_grid(n_osc=2)
    assert ds.oscillator.values.tolist() == [1, 2]
    xr.testing.assert_identical(ds, make_grid())


@pytest.mark.parametrize("osc", [1, 2, 3])
def test_three_oscillator_maps_show_the_selected_oscillator(osc):
    ds = make_grid(n_osc=3, seed=5)
    _, ax, art = plotting.plot_chaos_map(ds, osc)
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), _expected_map(ds, "chaotic", osc, 2))
    assert ax.get_title().startswith(f"oscillator {osc}: chaos domains")
    _, ax, art = plotting.plot_stick_class_map(ds, osc)
    np.testing.assert_array_equal(
        _mesh_codes(art["mesh"]), _expected_map(ds, "stick_class", osc, 5)
    )
    assert ax.get_title().startswith(f"oscillator {osc}: stick classes")


def test_maps_default_to_the_first_oscillator():
    ds = make_grid(n_osc=3).assign_coords(oscillator=[4, 5, 6])  # labels need not start at 1
    _, ax, art = plotting.plot_chaos_map(ds)
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), _expected_map(ds, "chaotic", 4, 2))
    assert "oscillator 4" in ax.get_title()
    with pytest.raises(ValueError, match=r"oscillator=1 not available; choose from \[4, 5, 6\]"):
        plotting.plot_stick_class_map(ds, 1)


def test_classification_three_oscillators_one_column_each():
    ds = make_grid(n_osc=3, seed=1)
    fig, axes, art = plotting.plot_classification(ds)
    assert axes.shape == (2, 3)
    assert len(fig.axes) == 2 * 4  # plus the legend column
    assert art["oscillators"] == [1, 2, 3]
    for col, osc in enumerate((1, 2, 3)):
        for row, (kind, var, failed) in enumerate(
            (("chaos", "chaotic", 2), ("stick", "stick_class", 5))
        ):
            panel = art[f"{kind}{osc}"]
            assert panel["mesh"].axes is axes[row, col]
            np.testing.assert_array_equal(
                _mesh_codes(panel["mesh"]), _expected_map(ds, var, osc, failed)
            )
            assert axes[row, col].get_title().startswith(f"oscillator {osc}: ")
    # the crosses of condition (5) follow each oscillator's own brief_stick
    for osc in (1, 2, 3):
        marked = (
            (ds.stick_class.sel(oscillator=osc) == 1)
            & (ds.brief_stick.sel(oscillator=osc) == 1)
            & (ds.status == 0)
        )
        assert len(art[f"stick{osc}"]["crosses"].get_offsets()) == int(marked.sum())
    labels = [t.get_text() for t in art["chaos_legend"].get_texts()]
    assert labels == ["regular", "chaotic", "failed (status != 0)"]
    fig.canvas.draw()


def test_classification_five_oscillators_selection():
    ds = make_grid(n_osc=5, seed=2)
    with pytest.warns(UserWarning, match=r"first 4 of 5 oscillators .*oscillators=\[2, 3, 4, 5\]"):
        _, axes, art = plotting.plot_classification(ds)  # default: the first 4 only
    assert axes.shape == (2, 4) and art["oscillators"] == [1, 2, 3, 4]
    assert "chaos5" not in art and "stick5" not in art
    fig, axes, art = plotting.plot_classification(ds, oscillators=[5, 2, 4])
    assert axes.shape == (2, 3) and art["oscillators"] == [5, 2, 4]
    assert set(art) == {
        "oscillators",
        "note",
        *(f"{kind}{osc}" for kind in ("chaos", "stick") for osc in (5, 2, 4)),
        "chaos_legend",
        "stick_legend",
    }
    for col, osc in enumerate((5, 2, 4)):
        assert art[f"chaos{osc}"]["mesh"].axes is axes[0, col]
        np.testing.assert_array_equal(
            _mesh_codes(art[f"chaos{osc}"]["mesh"]), _expected_map(ds, "chaotic", osc, 2)
        )
        assert axes[1, col].get_title().startswith(f"oscillator {osc}: stick classes")
    _, axes, art = plotting.plot_classification(ds, oscillators=3)  # a single label
    assert axes.shape == (2, 1) and art["oscillators"] == [3]
    fig.canvas.draw()


@pytest.mark.parametrize("one_d", [False, True])
def test_classification_says_which_oscillators_it_leaves_out(one_d):
    ds = make_grid(v0=V0_1D, T01=29.43, n_osc=5) if one_d else make_grid(n_osc=5)
    with pytest.warns(UserWarning, match="first 4 of 5"):
        fig, _, art = plotting.plot_classification(ds)
    assert fig.get_suptitle().startswith("oscillators 1-4 of 5")
    assert art["note"] is not None and art["note"].get_text() == fig.get_suptitle()
    fig, _, _ = plotting.plot_classification(ds, oscillators=[5, 2])
    assert fig.get_suptitle().startswith("oscillators 5, 2 of 5")
    fig, _, _ = plotting.plot_classification(ds, oscillators=3)
    assert fig.get_suptitle().startswith("oscillator 3 of 5")
    fig, _, art = plotting.plot_classification(ds, oscillators=[1, 2, 3, 4, 5])
    assert fig.get_suptitle() == "" and art["note"] is None  # all shown: no note
    fig, _, art = plotting.plot_classification(make_grid(n_osc=3))
    assert fig.get_suptitle() == "" and art["note"] is None


def test_long_axis_labels_are_wrapped_to_fit_the_panels():
    long_name = "velocity-weakening coefficient (every contact)"
    ds = make_grid(n_osc=4).rename(T01="delta")
    ds["delta"].attrs = {"long_name": long_name, "units": "s m-1"}
    fig, axes, _ = plotting.plot_classification(ds)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    for ax in axes.ravel():
        # wrapped between words (not after the hyphen), nothing lost
        assert ax.get_ylabel() == "velocity-weakening coefficient (every\ncontact) delta [s m-1]"
        label = ax.yaxis.label.get_window_extent(renderer)
        assert label.height <= ax.get_window_extent(renderer).height  # not clipped
        assert label.x0 >= 0
    # short labels stay on one line
    assert axes[0, 0].get_xlabel() == "belt velocity v0 [m s-1]"


def test_classification_one_oscillator_2d():
    ds = make_grid(n_osc=1, seed=4)
    fig, axes, art = plotting.plot_classification(ds)
    assert axes.shape == (2, 1) and set(art) >= {"chaos1", "stick1"}
    np.testing.assert_array_equal(
        _mesh_codes(art["chaos1"]["mesh"]), _expected_map(ds, "chaotic", 1, 2)
    )
    np.testing.assert_array_equal(
        _mesh_codes(art["stick1"]["mesh"]), _expected_map(ds, "stick_class", 1, 5)
    )
    assert "T01" in axes[0, 0].get_ylabel() and "oscillator 1" in axes[1, 0].get_title()
    fig.canvas.draw()


def test_classification_without_twin_test_leaves_out_the_chaos_row():
    ds = make_grid(n_osc=3).drop_vars(["chaotic", "divergence", "hyperchaotic"])
    fig, axes, art = plotting.plot_classification(ds)
    assert axes.shape == (1, 3)
    assert not [k for k in art if k.startswith("chaos")]
    for col, osc in enumerate((1, 2, 3)):
        assert art[f"stick{osc}"]["mesh"].axes is axes[0, col]
    # 1-D sweep without chaos either: a single strip panel
    one = make_grid(v0=V0_1D, T01=29.43, n_osc=1).drop_vars(["chaotic", "divergence"])
    _, axes, art = plotting.plot_classification(one)
    assert axes.shape == (1, 1) and "chaos" not in art and "stick" in art
    # without brief_stick: no crosses rather than an error; neither variable: an error
    _, _, art = plotting.plot_classification(ds.drop_vars("brief_stick"))
    assert art["stick1"]["crosses"] is None
    with pytest.raises(ValueError, match="brief_stick"):
        plotting.plot_classification(ds.drop_vars("brief_stick"), show_brief=True)
    with pytest.raises(ValueError, match="stick_class"):
        plotting.plot_classification(ds.drop_vars("stick_class"))
    fig.canvas.draw()


def test_classification_one_mass_1d_sweep_draws_strips():
    ds = make_grid(v0=V0_1D, T01=29.43, n_osc=1, seed=6)
    assert ds.chaotic.dims == ("v0", "oscillator")
    fig, axes, art = plotting.plot_classification(ds)
    assert axes.shape == (2, 1) and len(fig.axes) == 4
    chaos, stick = art["chaos"], art["stick"]
    np.testing.assert_array_equal(
        _mesh_codes(chaos["mesh"]), _expected_strips(ds, "chaotic", [1], 2)
    )
    np.testing.assert_array_equal(
        _mesh_codes(stick["mesh"]), _expected_strips(ds, "stick_class", [1], 5)
    )
    assert _mesh_codes(chaos["mesh"]).shape == (1, 6)
    # the strip colours are the advertised category colours of the data
    colours = {k: c for k, _, c in chaos["categories"]}
    expected = np.array([colours[int(c)] for c in _expected_strips(ds, "chaotic", [1], 2)[0]])
    np.testing.assert_allclose(_rgba_of_cells(chaos)[0], expected)
    # cells along the sorted, non-uniform v0; the oscillator named on the strip and title
    coords = chaos["mesh"].get_coordinates()
    np.testing.assert_allclose(coords[0, :, 0], [0.125, 0.375, 0.75, 1.25, 1.75, 2.5, 3.5])
    for ax in axes[:, 0]:
        assert _ytick_texts(ax) == ["oscillator 1"]
        assert ax.get_xlabel() == "belt velocity v0 [m s-1]"
        assert "oscillator 1" in ax.get_title() and "T01 = 29.43 N" in ax.get_title()
    # crosses of condition (5) at (v0, row 0)
    marked = (ds.stick_class.sel(oscillator=1) == 1) & (ds.brief_stick.sel(oscillator=1) == 1)
    marked &= ds.status == 0
    got = sorted(tuple(o) for o in np.asarray(stick["crosses"].get_offsets()))
    assert got == sorted((float(v), 0.0) for v in ds.v0.values[marked.values])
    assert len(got) > 0
    fig.canvas.draw()


def test_strips_several_oscillators_order_and_selection():
    ds = make_grid(v0=V0_1D, T01=29.43, n_osc=5, seed=7)
    _, ax, art = plotting.plot_chaos_strips(ds, [4, 1, 5])
    np.testing.assert_array_equal(
        _mesh_codes(art["mesh"]), _expected_strips(ds, "chaotic", [4, 1, 5], 2)
    )
    assert art["oscillators"] == [4, 1, 5]
    assert _ytick_texts(ax) == ["oscillator 4", "oscillator 1", "oscillator 5"]
    ylo, yhi = ax.get_ylim()
    assert ylo > yhi  # first oscillator (row 0) on top
    assert "oscillator" not in ax.get_title()  # the ticks name them
    with pytest.warns(UserWarning, match="first 4 of 5"):
        _, ax, art = plotting.plot_stick_class_strips(ds)  # default: first 4
    assert art["oscillators"] == [1, 2, 3, 4] and len(_ytick_texts(ax)) == 4
    np.testing.assert_array_equal(
        _mesh_codes(art["mesh"]), _expected_strips(ds, "stick_class", [1, 2, 3, 4], 5)
    )
    assert np.sum(_mesh_codes(art["mesh"]) == 5) == 4 * int((ds.status != 0).sum())
    _, axes, art = plotting.plot_classification(ds, oscillators=[1, 2, 3, 4, 5])
    assert axes.shape == (2, 1)
    np.testing.assert_array_equal(
        _mesh_codes(art["stick"]["mesh"]),
        _expected_strips(ds, "stick_class", [1, 2, 3, 4, 5], 5),
    )


def test_strip_layout_with_size_one_or_other_swept_dimension():
    # a size-1 second dimension is squeezed (quoted in the title) unless y is asked for
    ds = make_grid(T01=(29.43,), n_osc=3)
    _, axes, art = plotting.plot_classification(ds)
    assert axes.shape == (2, 1) and "chaos" in art
    assert "T01 = 29.43 N" in axes[0, 0].get_title()
    _, axes, art = plotting.plot_classification(ds, y="T01")
    assert axes.shape == (2, 3) and _mesh_codes(art["chaos2"]["mesh"]).shape == (1, 5)
    # a sweep over T01 alone: x defaults to the swept dimension
    ds = make_grid(v0=1.0, n_osc=2)
    _, ax, art = plotting.plot_chaos_strips(ds)
    assert "T01" in ax.get_xlabel() and "v0 = 1 m s-1" in ax.get_title()
    expected = ds.chaotic.where(ds.status == 0, 2).transpose("oscillator", "T01")
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), expected.values)
    # the 2-D map functions still need a second dimension
    with pytest.raises(ValueError, match="only one swept dimension"):
        plotting.plot_stick_class_map(ds)
    with pytest.raises(ValueError, match="extra swept dimension"):
        plotting.plot_chaos_strips(make_grid())


@pytest.mark.parametrize("n_osc", [1, 3, 5])
def test_chaos_congruence_counts_chaotic_oscillators(n_osc):
    ds = make_grid(n_osc=n_osc, seed=8)
    _, ax, art = plotting.plot_chaos_congruence(ds)
    codes = _mesh_codes(art["mesh"])
    count = (ds.chaotic != 0).sum("oscillator").transpose("T01", "v0").values
    ok = ds.status.transpose("T01", "v0").values == 0
    np.testing.assert_array_equal(codes[ok], count[ok])
    assert np.all(codes[~ok] == n_osc + 1) and _code(art, "failed") == n_osc + 1
    assert len(art["categories"]) == n_osc + 2
    assert _code(art, "none chaotic") == 0
    assert f"number of chaotic oscillators (of {n_osc})" in ax.get_title()
    if n_osc > 1:
        assert _code(art, f"all {n_osc} chaotic") == n_osc
        assert _code(art, f"1 of {n_osc} chaotic") == 1


def test_chaos_congruence_pair_of_a_chain():
    ds = make_grid(n_osc=5, seed=9)
    _, ax, art = plotting.plot_chaos_congruence(ds, [2, 5])
    codes = _mesh_codes(art["mesh"])
    c2 = ds.chaotic.sel(oscillator=2).transpose("T01", "v0").values != 0
    c5 = ds.chaotic.sel(oscillator=5).transpose("T01", "v0").values != 0
    ok = ds.status.transpose("T01", "v0").values == 0
    assert np.sum(codes == _code(art, "only oscillator 2")) == np.sum(c2 & ~c5 & ok)
    assert np.sum(codes == _code(art, "only oscillator 5")) == np.sum(~c2 & c5 & ok)
    assert np.sum(codes == _code(art, "both")) == np.sum(c2 & c5 & ok)
    assert "oscillators 2, 5" in ax.get_title()
    # the paper's pair keeps its plain title
    _, ax, _ = plotting.plot_chaos_congruence(make_grid())
    assert ax.get_title().startswith("chaos congruence\n")


_OSCILLATOR_CALLS = {
    "chaos_map": (lambda ds, traj, v: plotting.plot_chaos_map(ds, v), "oscillator"),
    "stick_map": (lambda ds, traj, v: plotting.plot_stick_class_map(ds, v), "oscillator"),
    "chaos_strips": (lambda ds, traj, v: plotting.plot_chaos_strips(ds.isel(T01=0), v), None),
    "stick_strips": (
        lambda ds, traj, v: plotting.plot_stick_class_strips(ds.isel(T01=0), v),
        None,
    ),
    "congruence": (lambda ds, traj, v: plotting.plot_chaos_congruence(ds, v), None),
    "classification": (
        lambda ds, traj, v: plotting.plot_classification(ds, oscillators=v),
        None,
    ),
    "phase_portrait": (lambda ds, traj, v: plotting.plot_phase_portrait(traj, v), None),
    "time_series": (lambda ds, traj, v: plotting.plot_time_series(traj, oscillator=v), None),
}


@pytest.mark.parametrize("name", list(_OSCILLATOR_CALLS))
def test_bad_oscillator_raises_naming_the_argument(name):
    """Single-oscillator functions (maps) take one label; the others a label or a list."""
    call, single = _OSCILLATOR_CALLS[name]
    arg = single or ("oscillator" if name in ("phase_portrait", "time_series") else "oscillators")
    ds, traj = make_grid(n_osc=3), make_trajectory(n_osc=3)
    with pytest.raises(ValueError, match=rf"^{arg}=7 not available; choose from \[1, 2, 3\]$"):
        call(ds, traj, 7)
    with pytest.raises(ValueError, match=rf"^{arg}='1'"):
        call(ds, traj, "1")
    if single:
        with pytest.raises(ValueError, match=rf"^{arg}=\[1, 2\] must be a single oscillator"):
            call(ds, traj, [1, 2])
        return
    with pytest.raises(ValueError, match=rf"^{arg}=\[2, 9\] \(oscillator\(s\) \[9\]\) not"):
        call(ds, traj, [2, 9])
    with pytest.raises(ValueError, match=rf"^{arg}=\[\] selects no oscillator"):
        call(ds, traj, [])
    with pytest.raises(ValueError, match=rf"^{arg}=\[2, 2\] repeats an oscillator"):
        call(ds, traj, [2, 2])
    # a valid list of labels (numpy integers too) is accepted
    call(ds, traj, np.array([3, 1]))


def test_phase_portrait_three_oscillators():
    traj = make_trajectory(v0=1.2, n_osc=3)
    fig, axes, art = plotting.plot_phase_portrait(traj)
    assert isinstance(axes, np.ndarray) and len(axes) == 3 and set(art) == {1, 2, 3}
    assert len(fig.axes) == 3
    keep = traj.time.values >= 60.0
    for a, osc in zip(axes, (1, 2, 3), strict=True):
        x = traj.position.sel(oscillator=osc).values[keep]
        np.testing.assert_array_equal(art[osc]["trajectory"].get_xdata(), x)
        stuck = traj.stuck.sel(oscillator=osc).values[keep] == 1
        sx = np.asarray(art[osc]["stick"].get_xdata())
        np.testing.assert_array_equal(sx[np.isfinite(sx)], x[stuck])
        assert art[osc]["trajectory"].axes is a
        assert a.get_title().startswith(f"oscillator {osc}")
        assert a.get_xlabel() == f"position x{osc} [m]"
        assert a.get_ylabel() == f"velocity x{osc}' [m s-1]"
    # distinct data per oscillator, so a mix-up of panels would be caught
    assert not np.array_equal(art[1]["trajectory"].get_xdata(), art[3]["trajectory"].get_xdata())
    _, axes, art = plotting.plot_phase_portrait(traj, [3, 1])
    assert len(axes) == 2 and list(art) == [3, 1] and art[3]["trajectory"].axes is axes[0]
    assert axes[0].get_xlabel() == "position x3 [m]"
    _, ax, art = plotting.plot_phase_portrait(traj, np.int64(3))
    assert isinstance(ax, Axes) and set(art) == {3}
    np.testing.assert_array_equal(
        art[3]["trajectory"].get_ydata(), traj.velocity.sel(oscillator=3).values[keep]
    )
    fig, ax = plt.subplots(1, 2)
    _, got, _ = plotting.plot_phase_portrait(traj, [2, 3], ax=ax)
    assert list(got) == list(ax)
    with pytest.raises(ValueError, match="3 Axes"):
        plotting.plot_phase_portrait(traj, ax=ax)
    fig.canvas.draw()


def test_phase_portrait_chain_defaults_and_wrapping():
    traj = make_trajectory(n_osc=6)
    with pytest.warns(UserWarning, match=r"first 4 of 6 .*oscillator=\["):
        fig, axes, art = plotting.plot_phase_portrait(traj)  # default: the first 4
    assert len(axes) == 4 and list(art) == [1, 2, 3, 4] and len(fig.axes) == 4
    fig, axes, art = plotting.plot_phase_portrait(traj, list(range(1, 7)))
    assert len(axes) == 6 and len(fig.axes) == 6  # 2 rows of at most 4, spare axes removed
    rows = {round(a.get_position().y0, 3) for a in axes}
    assert len(rows) == 2
    np.testing.assert_array_equal(
        art[6]["trajectory"].get_xdata(),
        traj.position.sel(oscillator=6).values[traj.time.values >= 60.0],
    )
    fig.canvas.draw()


def test_single_mass_trajectory():
    traj = make_trajectory(n_osc=1)
    _, axes, art = plotting.plot_phase_portrait(traj)
    assert len(axes) == 1 and set(art) == {1} and axes[0].get_title().startswith("oscillator 1")
    # without the oscillator dimension (selected away): named by the scalar coordinate
    chain = make_trajectory(n_osc=3)
    _, axes, art = plotting.plot_phase_portrait(chain.sel(oscillator=3))
    assert set(art) == {3} and axes[0].get_xlabel() == "position x3 [m]"
    _, _, art = plotting.plot_time_series(chain.sel(oscillator=2, drop=True))
    assert 1 in art and 2 not in art
    np.testing.assert_array_equal(art[1].get_ydata(), chain.position.sel(oscillator=2).values)


def test_time_series_any_oscillators():
    traj = make_trajectory(n_osc=6)
    with pytest.warns(UserWarning, match="first 4 of 6"):
        _, _, art = plotting.plot_time_series(traj, variable="velocity")
    assert [k for k in art if isinstance(k, int)] == [1, 2, 3, 4]  # default: first 4
    for osc in (1, 2, 3, 4):
        np.testing.assert_array_equal(art[osc].get_ydata(), traj.velocity.sel(oscillator=osc))
        assert art[osc].get_label() == f"oscillator {osc}"
    styles = {(art[o].get_color(), art[o].get_linestyle()) for o in (1, 2, 3, 4)}
    assert len(styles) == 4
    labels = [t.get_text() for t in art["legend"].get_texts()]
    assert labels[:4] == [f"oscillator {o}" for o in (1, 2, 3, 4)]
    _, _, one = plotting.plot_time_series(traj, oscillator=6)
    assert [k for k in one if isinstance(k, int)] == [6]
    _, _, some = plotting.plot_time_series(traj, oscillator=[5, 2])
    # an oscillator keeps its style whatever the selection
    assert (some[2].get_color(), some[2].get_linestyle()) == (
        art[2].get_color(),
        art[2].get_linestyle(),
    )
    np.testing.assert_array_equal(some[5].get_ydata(), traj.position.sel(oscillator=5).values)


def test_oscillator_dimension_without_coordinate():
    ds = make_grid(n_osc=3).drop_vars("oscillator")  # labelled 1..n
    _, ax, art = plotting.plot_chaos_map(ds, 3)
    expected = ds.chaotic.isel(oscillator=2).where(ds.status == 0, 2).transpose("T01", "v0")
    np.testing.assert_array_equal(_mesh_codes(art["mesh"]), expected.values)
    assert "oscillator 3" in ax.get_title()
    _, axes, _ = plotting.plot_phase_portrait(make_trajectory(n_osc=3).drop_vars("oscillator"))
    assert [a.get_title().split("\n")[0] for a in axes] == [f"oscillator {k}" for k in (1, 2, 3)]
