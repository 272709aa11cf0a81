"""The main job's command line: every bad argument or combination is an argparse error
(exit code 2) before anything is computed; no argument is silently dropped."""

import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

import stickslip_jax as ss
from stickslip_jax.__main__ import main


@pytest.fixture
def no_sweep(monkeypatch):
    """``classify_grid`` fails the test if the main job gets as far as computing."""

    def refuse(*args, **kwargs):
        raise AssertionError("the main job started computing")

    monkeypatch.setattr(ss, "classify_grid", refuse)


def _error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2, argv
    err = capsys.readouterr().err
    assert "error: " in err and "Traceback" not in err, err
    return err.splitlines()[-1]


SMALL = ["--v0", "1", "--T0", "10", "--no-progress"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        # --v0/--T0 give the section's axes; --grid replaces them (1)
        (["--grid", "T01=1,2", "--v0", "1.5", "--T0", "3"], "--v0 and --T0 give the section"),
        (["--grid", "T01=1,2", "--T0", "3"], "give every axis as --grid NAME=RANGE"),
        # --section with --grid fixes its value, so it may not be swept or set as well (1)
        (["--section", "T01=29.43", "--grid", "T01=1,2"], "--section T01= and --grid T01="),
        (["--section", "T01=29.43", "--grid", "v0=1", "--set", "T01=3"], "and --set T01="),
        (["--model", "chain", "--section", "T01=29.43"], "--section belongs to --model two_mass"),
        # one name, one value (2)
        (["--grid", "T01=1,2", "--set", "T01=5"], "T01 is both a --grid axis and a --set"),
        (["--grid", "T01=1,2", "--grid", "T01=3,4"], "--grid T01= given more than once"),
        (["--set", "m1=1", "--set", "m1=2"], "--set m1= given more than once"),
        (["--set", "T01=5"], "--set T01= fixes an axis of the section T02 = 19.62"),
        (["--set", "T02=5"], "use --section T02="),
        (["--grid", "T03=1,2"], "unknown parameter(s) ['T03'] of --model two_mass"),
        (["--set", "mass=1"], "unknown parameter(s) ['mass']"),
        (["--blocks", "3"], "--blocks belongs to --model chain"),
        # an axis of another model's default grid (was a TypeError after computing began)
        (["--model", "single_mass", "--set", "v0=1"], "--set v0= fixes an axis of the default"),
        (["--model", "chain", "--set", "delta=2"], "grid of --model chain (v0 x delta)"),
        # values the library refuses, refused up front with its message (5)
        (["--chunk-size", "0"], "`chunk_size` must be a positive integer, got 0"),
        (["--v0", "1,1"], "`v0` has repeated grid values"),
        (["--v0", "nan"], "`v0` (belt velocity) must be finite"),
        (["--rtol", "-1"], "`rtol` must be positive and finite, got -1.0"),
        (["--atol", "inf"], "`atol` must be positive and finite"),
        (["--set", "m1=-1"], "`m1` (mass 1) must be finite"),
        (["--section", "T02=nan"], "`T02`"),
        (["--v0", "0:inf:1"], "argument --v0: expected 'start:stop:step'"),
        (["--T0", "0:50:1e-9"], "values, more than 1000000; check the step"),
    ],
)
def test_bad_arguments_are_parser_errors(argv, message, capsys, no_sweep, tmp_path):
    out = tmp_path / "out"
    assert message in _error([*argv, "--output", str(out), "--no-plot"], capsys)
    assert not out.exists()  # refused before the output directory was made


def test_output_directory_is_checked_first(capsys, no_sweep, tmp_path):
    (tmp_path / "file").write_text("")
    for output, message in (
        ("/proc/stickslip_x", "--output '/proc/stickslip_x': cannot write there"),
        (str(tmp_path / "file"), "is not a directory"),
        (str(tmp_path / "file" / "sub"), "cannot write there"),
    ):
        assert message in _error([*SMALL, "--output", output], capsys)
    # a new directory is made before computing
    with pytest.raises(AssertionError, match="started computing"):
        main([*SMALL, "--output", str(tmp_path / "a" / "b")])
    assert (tmp_path / "a" / "b").is_dir()


class _Stop(Exception):
    pass


def test_option_objects_reach_classify_grid(monkeypatch, tmp_path, capsys):
    """The options go as objects, so a parameter named like a protocol option (the
    chain's ``delta``, swept by its default grid) is the parameter."""
    calls = []

    def record(system, **kwargs):
        calls.append((system, kwargs))
        raise _Stop  # before computing

    monkeypatch.setattr(ss, "classify_grid", record)
    argv = ["--model", "chain", "--blocks", "2", "--chunk-size", "3", "--rtol", "1e-6"]
    with pytest.raises(_Stop):
        main([*argv, "--output", str(tmp_path), "--no-progress"])
    system, kwargs = calls[0]
    assert system.n == 2 and kwargs["delta"].size == 10 and kwargs["v0"].size == 20
    assert isinstance(kwargs["protocol"], ss.Protocol)
    assert kwargs["numerics"].rtol == 1e-6 and kwargs["execution"].chunk_size == 3
    # --section with --grid is a fixed value, the rest keep the model's values
    calls.clear()
    with pytest.raises(_Stop):
        main(["--section", "T01=29.43", "--grid", "T02=10,20", "--output", str(tmp_path)])
    _, kwargs = calls[0]
    assert kwargs["T01"] == 29.43 and kwargs["T02"].tolist() == [10.0, 20.0]
    assert "v0" not in kwargs


def test_three_axes_skip_the_map(tmp_path, capsys):
    """More than two swept axes: the map is left out with a note, the rest is written;
    --section fixes T01 beside the grid."""
    argv = ["--grid", "v0=2.5", "--grid", "T02=19.62", "--grid", "m1=4", "--section", "T01=29.43"]
    assert main([*argv, "--output", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "no map: it draws one or two swept axes, this grid has 3 (v0, T02, m1)" in out
    assert "points: 1 (1 ok)" in out
    assert not list(tmp_path.glob("*.png"))
    with xr.open_dataset(tmp_path / "two_mass_v0_T02_m1.nc") as ds:
        assert dict(ds.sizes) == {"v0": 1, "T02": 1, "m1": 1, "oscillator": 2}
        assert float(ds.T01) == 29.43


def test_a_long_chain_maps_its_first_blocks(monkeypatch, tmp_path, capsys):
    """Five blocks: the map draws the first four and says so; the file has all five.
    (A stand-in for ``classify_grid``: the map and the file, not the solver, are
    tested here.)"""

    def five_blocks(system, *, v0, delta, **kwargs):
        assert system.n == 5
        shape = (v0.size, delta.size, 5)
        flags = {"flag_values": np.arange(5, dtype=np.int8), "flag_meanings": "a b c d e"}
        return xr.Dataset(
            {
                "chaotic": (("v0", "delta", "oscillator"), np.zeros(shape, np.int8)),
                "stick_class": (("v0", "delta", "oscillator"), np.ones(shape, np.int8), flags),
                "brief_stick": (("v0", "delta", "oscillator"), np.zeros(shape, np.int8)),
                "status": (("v0", "delta"), np.zeros(shape[:2], np.int8)),
            },
            coords={"v0": v0, "delta": delta, "oscillator": np.arange(1, 6)},
        )

    monkeypatch.setattr(ss, "classify_grid", five_blocks)
    argv = ["--model", "chain", "--blocks", "5", "--grid", "v0=0.4,0.8", "--grid", "delta=3"]
    assert main([*argv, "--output", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "(oscillators 1-4; all in chain_v0_delta.nc)" in out, out
    with xr.open_dataset(tmp_path / "chain_v0_delta.nc") as ds:
        assert ds.sizes["oscillator"] == 5


def test_no_traceback_from_the_command(tmp_path):
    """The console's view: exit code 2 and one error line, before any compiling."""
    command = [sys.executable, "-m", "stickslip_jax", *SMALL, "--output", "/proc/stickslip_x"]
    run = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert run.returncode == 2 and "Traceback" not in run.stderr, run.stderr
    assert "error: --output '/proc/stickslip_x': cannot write there" in run.stderr
    assert run.stdout == ""


def _stand_in(system, *, v0, T01, **kwargs):
    """A classification Dataset of the section's shape, computed from nothing."""
    shape = (v0.size, T01.size, 2)
    return xr.Dataset(
        {
            "chaotic": (("v0", "T01", "oscillator"), np.zeros(shape, np.int8)),
            "stick_class": (("v0", "T01", "oscillator"), np.ones(shape, np.int8)),
            "brief_stick": (("v0", "T01", "oscillator"), np.zeros(shape, np.int8)),
            "status": (("v0", "T01"), np.zeros(shape[:2], np.int8)),
        },
        coords={"v0": v0, "T01": T01, "oscillator": [1, 2]},
    )


def test_two_sections_get_two_files(monkeypatch, tmp_path, capsys):
    """The file names carry the section's value to 12 digits: 19.620001 wrote over
    19.62's files (``:g`` keeps 6), and 1234567 was named 1.23457e+06."""
    monkeypatch.setattr(ss, "classify_grid", _stand_in)
    for value in ("19.62", "19.620001", "1234567"):
        assert (
            main([*SMALL, "--no-plot", "--section", f"T02={value}", "--output", str(tmp_path)]) == 0
        )
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"section_T02_{v}.nc" for v in ("1234567", "19.62", "19.620001")]


def test_an_interrupted_write_keeps_the_earlier_file(monkeypatch, tmp_path, capsys):
    """Ctrl-C while the netCDF file is written: the file of the earlier run stays whole
    (it was truncated in place), and no temporary file is left."""

    monkeypatch.setattr(ss, "classify_grid", _stand_in)
    argv = [*SMALL, "--no-plot", "--output", str(tmp_path)]
    assert main(argv) == 0
    nc = tmp_path / "section_T02_19.62.nc"
    earlier = nc.read_bytes()

    def interrupted(self, path, *args, **kwargs):
        with open(path, "wb") as f:
            f.write(earlier[:100])
        raise KeyboardInterrupt

    monkeypatch.setattr(xr.Dataset, "to_netcdf", interrupted)
    with pytest.raises(KeyboardInterrupt):
        main(argv)
    assert nc.read_bytes() == earlier
    assert sorted(p.name for p in tmp_path.iterdir()) == [nc.name]
