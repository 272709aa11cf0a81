"""The public API and the Dataset contract of classify_grid and simulate."""

import json
import os
import subprocess
import sys

import diffrax
import jax
import numpy as np
import pytest
import xarray as xr

import stickslip_jax as ss


@pytest.fixture(scope="module")
def small():
    return ss.classify_grid(v0=np.array([1.0, 2.5]), T01=np.array([0.5, 30.0]), T02=19.62)


PER_OSC = (
    "amplitude",
    "divergence",
    "chaotic",
    "max_stick_time",
    "stick_count",
    "stick_fraction",
    "stick_class",
    "brief_stick",
)
PER_POINT = ("hyperchaotic", "status", "n_steps")


def test_dims_and_coords(small):
    assert dict(small.sizes) == {"v0": 2, "T01": 2, "oscillator": 2}
    np.testing.assert_array_equal(small.oscillator.values, [1, 2])
    np.testing.assert_array_equal(small.v0.values, [1.0, 2.5])
    # Scalars are scalar coordinates.
    for name in ("T02", "m1", "m2", "k1", "k2", "vstar1", "vstar2"):
        assert name in small.coords and small.coords[name].ndim == 0
    assert float(small.T02) == 19.62
    assert float(small.k1) == 11.77
    for name in small.coords:
        assert "long_name" in small[name].attrs and "units" in small[name].attrs, name


def test_variables_and_attrs(small):
    for name in PER_OSC:
        assert small[name].dims == ("v0", "T01", "oscillator"), name
    for name in PER_POINT:
        assert small[name].dims == ("v0", "T01"), name
    for name, var in small.data_vars.items():
        assert var.attrs.get("long_name"), name
        assert "units" in var.attrs, name
    for name in ("chaotic", "stick_class", "status", "brief_stick", "hyperchaotic"):
        var = small[name]
        assert np.issubdtype(var.dtype, np.integer), name
        values = np.asarray(var.attrs["flag_values"])
        meanings = var.attrs["flag_meanings"].split()
        assert len(values) == len(meanings), name
        assert set(np.unique(var.values)) <= set(values.tolist()), name
    assert small.status.attrs["flag_meanings"].split()[:2] == ["ok", "max_steps_reached"]
    assert small.stick_class.attrs["flag_meanings"].split()[0] == "slip_slip"
    assert small.amplitude.attrs["units"] == "m"
    assert small.max_stick_time.attrs["units"] == "s"


def test_global_attrs_are_netcdf_safe(small):
    for key, value in small.attrs.items():
        assert isinstance(value, str | int | float | np.ndarray | np.number), (key, value)
        assert not isinstance(value, bool), key
    config = json.loads(small.attrs["config_json"])
    assert config["alpha"] == pytest.approx(1 / 3)
    assert config["delta"] == 0.1
    assert config["perturbation"] == 0.005
    assert config["t_end"] == 120.0 and config["t_transient"] == 60.0
    assert config["solver"] == "Tsit5"
    assert config["rtol"] == 1e-8
    assert small.attrs["source"] == f"stickslip_jax {ss.__version__}"
    assert small.attrs["Conventions"].startswith("CF-")
    assert "Awrejcewicz" in small.attrs["references"]


def test_the_attributes_tell_two_structures_apart(small):
    """The laws, forces (and their static ``mass``) and fixed matrices are in the
    attributes: two chains forced on different blocks gave identical attributes."""
    from stickslip_jax import models

    assert small.attrs["system_template"].startswith("TwoMassBelt( v0=0.0, T01=0.0")

    stiffness = [[2.0, -1.0], [-1.0, 2.0]]
    forcing = models.HarmonicForcing(F=0.5, mass=2)
    out = ss.simulate(models.BeltSystem(stiffness, forces=forcing), t_end=1.0)
    template = out.attrs["system_template"]
    assert "friction_law=Coulomb(" in template and "HarmonicForcing(" in template
    assert "mass=2" in template
    assert json.loads(out.attrs["config_json"])["system_structure"]["data"][0] == stiffness


def test_netcdf_round_trip(small, tmp_path):
    path = tmp_path / "grid.nc"
    small.to_netcdf(path)
    with xr.open_dataset(path) as back:
        back = back.load()
    xr.testing.assert_identical(back, small)
    for name in small.variables:
        assert back[name].dtype == small[name].dtype, name


def test_indicator_consistency(small):
    ok = small.status == 0
    assert bool(ok.all())
    # chaotic <=> divergence > alpha; hyperchaotic <=> both chaotic.
    assert ((small.divergence > 1 / 3) == (small.chaotic == 1)).all()
    both = (small.chaotic.sel(oscillator=1) == 1) & (small.chaotic.sel(oscillator=2) == 1)
    assert ((small.hyperchaotic == 1) == both).all()
    # stick class 0 <=> no stick interval; fractions within [0, 1].
    assert ((small.stick_class == 0) == (small.stick_count == 0)).all()
    assert ((small.stick_fraction >= 0) & (small.stick_fraction <= 1)).all()
    # the longest interval cannot exceed the total stuck time.
    assert (small.max_stick_time <= small.stick_fraction * 60.0 + 1e-9).all()
    # condition (5) as defined
    cond = (small.v0 * small.max_stick_time > 0.1 * small.amplitude) & (small.stick_count > 0)
    assert ((small.brief_stick == 1) == cond).all()


def test_scalar_point_and_default_order():
    ds = ss.classify_grid(v0=2.5, T01=30.0, T02=np.array([19.62]))
    assert dict(ds.sizes) == {"T02": 1, "oscillator": 2}
    assert float(ds.v0) == 2.5
    # Order of swept dims is the canonical parameter order, whatever the call order.
    ds2 = ss.classify_grid(T02=np.array([19.62]), T01=np.array([30.0]), v0=np.array([2.5]))
    assert ds2.amplitude.dims == ("v0", "T01", "T02", "oscillator")
    np.testing.assert_allclose(
        ds2.amplitude.values.reshape(2), ds.amplitude.values.reshape(2), rtol=1e-12
    )


def test_other_parameter_as_dimension():
    ds = ss.classify_grid(v0=2.5, T01=30.0, T02=19.62, k2=np.array([7.85, 9.0]))
    assert ds.amplitude.dims == ("k2", "oscillator")
    assert ds.k2.attrs["units"] == "N m-1"


def test_simulate_contract():
    traj = ss.simulate(v0=2.5, T01=30.0, T02=19.62, t_end=20.0, dt_save=0.05)
    assert traj.position.dims == ("oscillator", "time")
    assert traj.time.values[0] == 0.0 and traj.time.values[-1] == pytest.approx(20.0)
    assert traj.attrs["t_transient"] == 10.0
    np.testing.assert_allclose(traj.position.isel(time=0).values, [0.01, 0.01])
    np.testing.assert_allclose(traj.velocity.isel(time=0).values, [0.5, 0.5])
    for name in ("position", "velocity", "stuck"):
        assert traj[name].attrs["units"]
    # While a mass is stuck it moves with the belt.
    stuck = traj.stuck.values == 1
    assert stuck.any()
    np.testing.assert_allclose(traj.velocity.values[stuck], 2.5, atol=1e-4)
    # Batches add leading dimensions.
    batch = ss.simulate(v0=np.array([1.0, 2.5]), T01=30.0, T02=19.62, t_end=20.0, dt_save=0.05)
    assert batch.position.dims == ("v0", "oscillator", "time")
    np.testing.assert_allclose(batch.position.sel(v0=2.5).values, traj.position.values, rtol=1e-10)


def test_main_job_small(tmp_path, capsys):
    from stickslip_jax.__main__ import main

    code = main(["--v0", "1.0,2.5", "--T0", "0.5,30", "--output", str(tmp_path)])
    assert code == 0
    out = capsys.readouterr().out
    assert "points: 4 (4 ok)" in out
    nc = tmp_path / "section_T02_19.62.nc"
    png = tmp_path / "section_T02_19.62.png"
    assert nc.exists() and png.exists() and png.stat().st_size > 10_000
    with xr.open_dataset(nc) as ds:
        assert dict(ds.sizes) == {"v0": 2, "T01": 2, "oscillator": 2}
    code = main(
        [
            "--section",
            "T01=29.43",
            "--v0",
            "2.5",
            "--T0",
            "19.62",
            "--output",
            str(tmp_path),
            "--no-plot",
            "--no-progress",
        ]
    )
    assert code == 0
    with xr.open_dataset(tmp_path / "section_T01_29.43.nc") as ds:
        assert "T02" in ds.dims and float(ds.T01) == 29.43


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"m1": 0.0}, "m1"),
        ({"m2": -1.0}, "m2"),
        ({"k1": -1.0}, "k1"),
        ({"k2": np.array([1.0, -2.0])}, "k2"),
        ({"vstar1": 0.0}, "vstar1"),
        ({"T01": -1.0}, "T01"),
        ({"T02": np.nan}, "T02"),
        ({"v0": "fast"}, "v0"),
        ({"v0": "0.3"}, "v0"),  # numpy would read 0.3
        ({"v0": True}, "v0"),  # and 1.0
        ({"T01": [True, False]}, "T01"),
        ({"v0": np.array([1.0, np.inf])}, "v0"),
        ({"v0": np.array([])}, "v0"),
        ({"v0": np.ones((2, 2))}, "v0"),
        ({"v0": np.array([1.0, 1.0])}, "v0"),
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": 1.0}, "alpha"),
        ({"delta": 1.5}, "delta"),
        ({"delta": -0.1}, "delta"),
        ({"t_transient": 0.0}, "t_transient"),
        ({"t_transient": 120.0}, "t_transient"),
        ({"t_end": -1.0}, "t_end"),
        ({"perturbation": 0.5}, "perturbation"),
        ({"perturbation": 0.0}, "perturbation"),
        ({"y0": (0.0, 1.0)}, "y0"),
        ({"rtol": 0.0}, "rtol"),
        ({"rtol": 1e-20}, "below the resolution of float64"),
        ({"rtol": 1e-8, "dtype": "float32"}, "below the resolution of float32"),
        ({"max_steps": 0}, "max_steps"),
        ({"dtype": "int32"}, "dtype"),
        ({"solver": diffrax.Euler()}, "solver"),
        ({"twin_components": ("x3",)}, "twin_components"),
        ({"regularisation": 2.0}, "band"),
        ({"chunk_size": 0}, "chunk_size"),
        ({"queue": "yes"}, "queue"),
        ({"not_a_parameter": 1.0}, "not_a_parameter"),
        ({"T03": 1.0}, "T03"),
    ],
)
def test_bad_input_names_the_argument(kwargs, name):
    args = {"v0": 2.5, "T01": 30.0, "T02": 19.62, **kwargs}
    with pytest.raises(ValueError, match=name):
        ss.classify_grid(**args)


def test_physical_boundary_values_are_allowed():
    """Zero springs, zero friction and a belt moving either way are physical systems."""
    ds = ss.classify_grid(
        v0=np.array([-1.0, 0.0, 1.0]), T01=0.0, T02=19.62, k1=0.0, t_end=20.0, t_transient=10.0
    )
    assert (ds.status == 0).all()
    # v0 = 0: mass 2 never slips once stuck; v0 -> -v0 mirrors the motion (odd law).
    mirror = ss.classify_grid(
        v0=np.array([1.0, -1.0]), T01=30.0, T02=19.62, k2=0.0, y0=(0.0, 0.0, 0.0, 0.0),
        t_end=20.0, t_transient=10.0,
    )  # fmt: skip
    np.testing.assert_allclose(
        mirror.amplitude.sel(v0=1.0).values, mirror.amplitude.sel(v0=-1.0).values, rtol=1e-9
    )


def test_option_objects_and_keywords():
    from stickslip_jax import models

    proto = ss.Protocol(t_end=20.0, t_transient=10.0)
    a = ss.classify_grid(v0=np.array([1.0, 2.5]), protocol=proto)
    b = ss.classify_grid(v0=np.array([1.0, 2.5]), t_end=20.0, t_transient=10.0)
    for name in a.data_vars:
        np.testing.assert_array_equal(a[name].values, b[name].values)
    with pytest.raises(ValueError, match="either"):
        ss.classify_grid(v0=1.0, protocol=proto, t_end=30.0)
    with pytest.raises(TypeError, match="Protocol"):
        ss.classify_grid(v0=1.0, protocol={"t_end": 30.0})
    # A name that is both a parameter and an option is refused until the option object
    # is given; then it is the parameter.
    system = models.SingleMassBelt(friction=models.InverseVelocity())
    with pytest.raises(ValueError, match="both the parameter `delta`"):
        ss.classify_grid(system, delta=np.array([1.0, 2.0]))
    ds = ss.classify_grid(
        system, delta=np.array([1.0, 2.0]), protocol=ss.Protocol(t_end=20.0, t_transient=10.0)
    )
    assert ds.delta.attrs["long_name"] == "velocity-weakening coefficient"
    assert ds.attrs["delta"] == 0.1  # the protocol's


def test_single_indicator_name():
    # A name is one indicator, not a sequence of letters: the default's own name through
    # classify_grid (the program of test_scalar_point_and_default_order), another one
    # resolved (its Dataset: test_chaos.py's orbit tests).
    from stickslip_jax.indicators import resolve_indicators

    ds = ss.classify_grid(v0=2.5, T01=30.0, T02=np.array([19.62]), indicators="twin")
    assert ds.attrs["indicators"] == "twin" and "divergence" in ds
    (orbit,) = resolve_indicators("orbit", t_transient=15.0, t_end=30.0, dtype=np.dtype("float64"))
    assert isinstance(orbit, ss.OrbitTest)
    with pytest.raises(ValueError, match="unknown indicator 'lyapunovs'"):
        ss.classify_grid(v0=2.5, indicators="lyapunovs")
    with pytest.raises(TypeError, match="indicators"):
        ss.classify_grid(v0=2.5, indicators=[ss.TwinTest, 3])


def test_simulate_bad_input():
    with pytest.raises(ValueError, match="unknown_option"):
        ss.simulate(unknown_option=1)
    with pytest.raises(ValueError, match="ts"):
        ss.simulate(ts=np.array([2.0, 1.0]))
    with pytest.raises(ValueError, match="m1"):
        ss.simulate(m1=-1.0)


def test_regularisation_checks():
    with pytest.raises(ValueError, match="band"):
        ss.Regularisation(band=0.0)
    with pytest.raises(ValueError, match="band"):
        ss.Regularisation(band=float("nan"))
    assert ss.Regularisation().band == 1e-5


def test_numpy_scalars_are_numbers_and_bools_are_not():
    """A NumPy scalar (``np.float32``, from an array's element) is taken where a number
    is asked for; it was refused by the options that checked for ``int | float``."""
    band = np.float32(2e-6)
    numerics = ss.Numerics(regularisation=band)
    assert numerics.regularisation.band == float(band)
    assert numerics.resolved_values()[2] == float(band)
    assert ss.Execution(memory_budget=np.float32(2**29)).memory_budget == 2**29
    assert ss.Execution(wait=np.int64(3)).wait == 3
    assert ss.keep_memory_maps(np.float32(1.0)) is False
    for refused in (np.True_, True, "1e-6"):
        with pytest.raises(ValueError, match="regularisation"):
            ss.Numerics(regularisation=refused)
    with pytest.raises(ValueError, match="memory_budget"):
        ss.Execution(memory_budget=np.True_)
    with pytest.raises(ValueError, match="share"):
        ss.keep_memory_maps(np.True_)


def test_main_job_shards_over_cpu_devices(tmp_path):
    """``--cpu-devices 1`` starts JAX with one CPU device; its results equal those of this
    process on its devices (one per core by default, the package's setting)."""
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_PLATFORMS"] = "cpu"
    command = [sys.executable, "-m", "stickslip_jax", "--v0", "1.0,2.5", "--T0", "0.5,30"]
    command += ["--output", str(tmp_path), "--no-plot", "--no-progress", "--cpu-devices", "1"]
    run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600, check=True)
    assert "points on 1 device(s)" in run.stdout
    one = xr.load_dataset(tmp_path / "section_T02_19.62.nc")
    here = ss.classify_grid(v0=np.array([1.0, 2.5]), T01=np.array([0.5, 30.0]), T02=19.62)
    assert set(here.data_vars) == set(one.data_vars)
    for name, var in one.data_vars.items():
        np.testing.assert_array_equal(here[name].values, var.values, err_msg=name)


def test_init_cpu_devices_leaves_the_environment_alone(monkeypatch):
    from stickslip_jax.__main__ import init_cpu_devices

    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_thunk_runtime=true")
    n = init_cpu_devices(4)  # JAX already started in this process: no effect
    assert n == jax.local_device_count()
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_thunk_runtime=true"


def test_main_job_other_models(tmp_path, capsys):
    from stickslip_jax.__main__ import main

    out = tmp_path / "one"
    args = ["--model", "single_mass", "--grid", "v0=0.2,0.4", "--set", "kinetic=0.6"]
    assert main([*args, "--output", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert "points: 2 (2 ok)" in text and "oscillator 1" in text and "oscillator 2" not in text
    with xr.open_dataset(out / "single_mass_v0.nc") as ds:
        assert dict(ds.sizes) == {"v0": 2, "oscillator": 1}
        assert float(ds.kinetic) == 0.6
    assert (out / "single_mass_v0.png").stat().st_size > 5_000  # a 1-D grid: strips
    chain = ["--model", "chain", "--blocks", "3", "--grid", "v0=0.5,1.5", "--no-plot"]
    assert main([*chain, "--output", str(tmp_path / "c"), "--no-progress"]) == 0
    assert "stick classes, oscillator 3" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["--model", "chain", "--grid", "T01=1,2", "--output", str(tmp_path)])
    assert "unknown parameter(s) ['T01']" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--model", "single_mass", "--v0", "1,2", "--output", str(tmp_path)])


def test_cli_ranges_and_errors():
    import argparse

    from stickslip_jax.__main__ import main, parse_range

    np.testing.assert_allclose(parse_range("0.1:0.5:0.1"), [0.1, 0.2, 0.3, 0.4, 0.5])
    np.testing.assert_allclose(parse_range("0:50:25"), [0, 25, 50])
    np.testing.assert_allclose(parse_range("1.0,2.5"), [1.0, 2.5])
    np.testing.assert_allclose(parse_range("3"), [3.0])
    for bad in ("1:0:0.1", "0:1:0", "0:1", "a,b", "1::2"):
        with pytest.raises(argparse.ArgumentTypeError, match="expected"):
            parse_range(bad)
    for argv in (
        ["--section", "T03=1"],
        ["--cpu-devices", "0"],
        ["--blocks", "0", "--model", "chain"],
        ["--set", "k2=1,2"],
        ["--dtype", "float16"],
    ):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2, argv


def test_cli_options_reach_classify_grid(tmp_path, capsys):
    """--dtype, --rtol/--atol and the summary's counts against the Dataset."""
    from stickslip_jax.__main__ import main

    args = ["--v0", "1.0,2.5", "--T0", "0.5:30.5:30", "--no-plot", "--no-progress"]
    args += ["--dtype", "float32", "--rtol", "1e-5", "--atol", "1e-6", "--chunk-size", "4"]
    assert main([*args, "--output", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    with xr.open_dataset(tmp_path / "section_T02_19.62.nc") as ds:
        assert ds.amplitude.dtype == np.float32
        assert ds.attrs["rtol"] == 1e-5 and ds.attrs["atol"] == 1e-6
        assert ds.attrs["dtype"] == "float32" and ds.attrs["chunk_size"] == 4
        np.testing.assert_allclose(ds.T01.values, [0.5, 30.5])
        c1 = int(ds.chaotic.sel(oscillator=1).sum())
        c2 = int(ds.chaotic.sel(oscillator=2).sum())
        both = int(ds.hyperchaotic.sum())
        classes = ds.stick_class.sel(oscillator=2).values.ravel().tolist()
    assert f"chaotic: oscillator 1 {c1}, oscillator 2 {c2}, both (hyper-chaotic) {both}" in out
    counts = ", ".join(f"{m} {classes.count(k)}" for k, m in enumerate(ss.STICK_CLASS_MEANINGS))
    assert f"stick classes, oscillator 2: {counts}" in out
