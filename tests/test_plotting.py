"""Tests of ``stickslip_jax.plotting`` on small synthetic Datasets (no jax needed).

The plotting module is loaded straight from its file so that these tests neither import
jax nor the package ``__init__`` (which pulls in the simulator).  The Datasets follow the
output contracts of ``classify_grid`` and ``simulate``.
"""

from __future__ import annotations

import ast
import importlib.util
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

PLOTTING_PATH = Path(__file__).resolve().parents[1] / "stickslip_jax" / "plotting.py"


def _load_plotting():
    name = "_stickslip_jax_plotting_standalone"
    spec = importlib.util.spec_from_file_location(name, PLOTTING_PATH)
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
) -> xr.Dataset:
    """``classify_grid``-like Dataset over (v0, T01[, T02]) with a few failed points."""
    rng = np.random.default_rng(seed)
    coords = {"v0": _coord("v0", v0), "T01": _coord("T01", T01), "T02": _coord("T02", T02)}
    swept = [n for n in ("v0", "T01", "T02") if coords[n].ndim == 1]
    shape = tuple(coords[n].size for n in swept)
    coords["oscillator"] = xr.DataArray(np.array([1, 2]), dims=("oscillator",))
    coords["m1"] = xr.DataArray(4.0, attrs={"units": "kg", "long_name": "mass 1"})
    dims = (*swept, "oscillator")
    full = (*shape, 2)

    chaotic = rng.integers(0, 2, size=full).astype(np.int8)
    stick_class = rng.integers(0, 5, size=full).astype(np.int8)
    brief = rng.integers(0, 2, size=full).astype(np.int8)
    brief[..., 0].flat[:3] = 1  # guarantee some crosses on oscillator 1 ...
    stick_class[..., 0].flat[:3] = 1
    status = np.zeros(shape, dtype=np.int8)
    bad = [1, min(5, status.size - 1)]
    status.flat[bad] = [1, 3]  # ... and failed points, flagged chaotic / class 1 / brief
    chaotic.reshape(-1, 2)[bad] = 1
    stick_class.reshape(-1, 2)[bad] = 1
    brief.reshape(-1, 2)[bad] = 1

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


def make_trajectory(v0=1.0, t_end=120.0, dt=0.02, t_transient=60.0, as_attr=False):
    """``simulate``-like Dataset of one stick-slip trajectory per oscillator."""
    t = np.arange(0.0, t_end, dt)
    x1, w1, s1 = _stick_slip_cycle(t, v0, -0.8, 0.9, 1.7)
    x2, w2, s2 = _stick_slip_cycle(t, v0, -0.3, 1.6, 1.3)
    decay = 0.5 * np.exp(-t / 8.0)
    ds = xr.Dataset(
        {
            "position": (
                ("oscillator", "time"),
                np.stack([x1 + decay, x2 - decay]),
                {"units": "m", "long_name": "position"},
            ),
            "velocity": (
                ("oscillator", "time"),
                np.stack([w1, w2]),
                {"units": "m s-1", "long_name": "velocity"},
            ),
            "stuck": (
                ("oscillator", "time"),
                np.stack([s1, s2]).astype(np.int8),
                {
                    "units": "1",
                    "long_name": "stick state",
                    "flag_values": np.array([0, 1]),
                    "flag_meanings": "slipping stuck",
                },
            ),
        },
        coords={
            "oscillator": ("oscillator", np.array([1, 2])),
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


def test_module_imports_no_jax_nor_package():
    tree = ast.parse(PLOTTING_PATH.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, "plotting must not use relative imports"
            names.add(node.module.split(".")[0])
    assert not names & {"jax", "jaxlib", "diffrax", "equinox", "stickslip_jax"}
    assert set(plotting.__all__) >= {
        "plot_chaos_map",
        "plot_chaos_congruence",
        "plot_stick_class_map",
        "plot_classification",
        "plot_phase_portrait",
        "plot_time_series",
    }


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
