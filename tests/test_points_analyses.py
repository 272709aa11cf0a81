"""``simulate`` and ``sensitivity_map`` at points given one by one (``layout="points"``).

A point's trajectory and sensitivities are a grid's through it, bit for bit; the grid's
are checked against the exact event-driven solution (tests/test_paths.py,
tests/test_solve.py) and against finite differences of it (tests/test_gradients.py,
tests/test_systems.py) elsewhere."""

import matplotlib
import matplotlib.pyplot as plt
import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, plotting

matplotlib.use("Agg")

#: A one-mass Stribeck oscillator and a short protocol (the map's bookkeeping tests').
SHORT = {"t_end": 4.0, "t_transient": 2.0}


def _stribeck():
    return models.SingleMassBelt(friction=models.Stribeck(static=1.0, kinetic=0.5, v_s=0.1))


def test_trajectories_at_points_are_the_grids():
    """Out of order, one point repeated, chaotic and regular points (Figs. 7 and 9)."""
    v0 = np.array([2.5, 1.0, 2.5, 1.0])
    T01 = np.array([30.0, 30.0, 10.0, 30.0])
    kw = {"T02": 19.62, "t_end": 10.0, "dt_save": 0.25}
    traj = ss.simulate(v0=v0, T01=T01, layout="points", **kw)
    grid = ss.simulate(v0=np.array([1.0, 2.5]), T01=np.array([10.0, 30.0]), **kw)
    assert dict(traj.sizes) == {"point": 4, "oscillator": 2, "time": 41}
    assert traj.v0.dims == traj.T01.dims == ("point",) and traj.T02.dims == ()
    np.testing.assert_array_equal(traj.v0.values, v0)
    assert traj.attrs["layout"] == "points" and traj.attrs["swept"] == "v0,T01"
    assert grid.attrs["layout"] == "grid"
    for name in traj.variables:
        assert {"long_name", "units"} <= set(traj[name].attrs), name
    for k in range(v0.size):
        ours, want = traj.isel(point=k), grid.sel(v0=v0[k], T01=T01[k])
        for name in grid.data_vars:
            np.testing.assert_array_equal(ours[name].values, want[name].values, err_msg=name)
    # A point is a single trajectory for the plots (they say which dimension to select).
    plt.close(plotting.plot_phase_portrait(traj.isel(point=1)).fig)
    with pytest.raises(ValueError, match=r"traj.sel\(point=...\)"):
        plotting.plot_phase_portrait(traj)


def test_a_chains_trajectories_at_points():
    """Three blocks, two parameters zipped: the same as the grid's points."""
    chain = models.SpringBlockChain(3, friction=models.InverseVelocity(static=1.0, delta=1.0))
    kw = {"t_end": 6.0, "dt_save": 0.5}
    traj = ss.simulate(
        chain, v0=np.array([1.2, 0.2]), k_c=np.array([1.2, 1.0]), layout="points", **kw
    )
    grid = ss.simulate(chain, v0=np.array([0.2, 1.2]), k_c=np.array([1.0, 1.2]), **kw)
    assert dict(traj.sizes) == {"point": 2, "oscillator": 3, "time": 13}
    for k, (v0, k_c) in enumerate([(1.2, 1.2), (0.2, 1.0)]):
        for name in grid.data_vars:
            np.testing.assert_array_equal(
                traj[name].isel(point=k).values, grid[name].sel(v0=v0, k_c=k_c).values
            )


def test_sensitivities_at_points_are_the_grids():
    """The classification is classify_points' (computed, or given); each point's
    amplitudes and derivatives are the grid's through it, bit for bit."""
    stribeck = _stribeck()
    v0, v_s = np.array([0.6, 0.3, 0.6]), np.array([0.1, 0.1, 0.2])
    wrt = ("v0", "v_s")
    ds = ss.sensitivity_map(system=stribeck, v0=v0, v_s=v_s, wrt=wrt, layout="points", **SHORT)
    grid = ss.sensitivity_map(
        system=stribeck, v0=np.array([0.3, 0.6]), v_s=np.array([0.1, 0.2]), wrt=wrt, **SHORT
    )
    assert dict(ds.sizes) == {"point": 3, "oscillator": 1}
    assert ds.v_s.dims == ("point",) and ds.attrs["layout"] == "points"
    for name in ds.variables:
        assert {"long_name", "units"} <= set(ds[name].attrs), name
    assert (ds.status == 0).all() and (ds.classification_status == 0).all()
    for k in range(v0.size):
        ours, want = ds.isel(point=k), grid.sel(v0=v0[k], v_s=v_s[k])
        for name in grid.data_vars:
            np.testing.assert_array_equal(ours[name].values, want[name].values, err_msg=name)
    # Points that differ give different derivatives (not one point repeated).
    assert len(set(ds.d_amplitude_d_v0.values.ravel().tolist())) == 3

    given = ss.classify_points(stribeck, v0=v0, v_s=v_s, **SHORT)
    again = ss.sensitivity_map(
        system=stribeck, v0=v0, v_s=v_s, wrt=wrt, layout="points", classification=given, **SHORT
    )
    for name in ds.data_vars:
        np.testing.assert_array_equal(again[name].values, ds[name].values, err_msg=name)


def test_a_classification_of_the_other_layout_or_points_is_refused():
    """Refused by name before the map's own solves: a grid's classification for points
    and the other way round, other point values, the same points in another order."""
    stribeck = _stribeck()
    v0 = np.array([0.3, 0.6])
    points = ss.classify_points(stribeck, v0=v0, **SHORT)
    grid = ss.classify_grid(stribeck, v0=v0, **SHORT)

    def refused(classification, match, layout="points", **values):
        with pytest.raises(ValueError, match=match):
            ss.sensitivity_map(
                system=stribeck,
                **(values or {"v0": v0}),
                wrt="v0",
                layout=layout,
                classification=classification,
                **SHORT,
            )

    refused(grid, r"of 'classify_grid', not of classify_points \(call the map with layout='grid'")
    refused(
        points,
        r"of 'classify_points', not of classify_grid \(call the map with layout='poi",
        "grid",
    )
    refused(points, r"`v0` differs from the map's points: \[0.3 0.6\] vs \[0.6 0.3\]", v0=v0[::-1])
    refused(points, r"`v0` differs", v0=np.array([0.3, 0.7]))
    bare = points[["chaotic", "status"]].drop_attrs()
    refused(bare.drop_vars("v0"), "does not give `v0` along `point`")
    refused(bare, "does not have the grid's `v0` axis", "grid")
    # The paper's system without values: its one point (a grid's section for a grid).
    titled = bare.assign_attrs(title="stickslip_jax classify_grid")
    with pytest.raises(ValueError, match="not of classify_points"):
        ss.sensitivity_map(layout="points", classification=titled)
    with pytest.raises(ValueError, match="`layout` must be 'grid'"):
        ss.sensitivity_map(system=stribeck, v0=v0, layout="zipped", **SHORT)
    with pytest.raises(ValueError, match="`layout` must be 'grid'"):
        ss.simulate(stribeck, v0=v0, layout=None)
    with pytest.raises(ValueError, match=r"one length, got \{'v0': 2, 'k': 3\}"):
        ss.simulate(stribeck, v0=v0, k=np.array([1.0, 2.0, 3.0]), layout="points")
