"""Differentiable amplitudes (issue 4): derivatives against the exact reference.

Reference values come from ``stickslip_jax.testing`` (event-driven, SciPy, no shared code)
or from the closed-form solution of the frictionless (linear) case, never from the code
under test. The derivative of the exact amplitude is estimated by central finite
differences; the step study (``test_fd_step_plateau``, and the full one marked slow)
shows the plateau in ``h`` that makes the comparison meaningful: the exact amplitude is
a smooth function of the parameters at the regular points used, so the central
difference converges like ``h^2`` until the reference's ``~1e-11`` rounding takes over
at ``h ~ 1e-6``; ``h = 1e-4`` sits on the plateau (relative spread < 1e-5).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize
import xarray as xr

import stickslip_jax as ss
from stickslip_jax import testing as R

#: Regular points (v0, T01, T02) of the paper: Figures 9, 10 (oscillator 1 slip-slip,
#: oscillator 2 stick-slip) and 11a (both stick-slip).
REGULAR = {
    "fig9": (2.5, 30.0, 19.62),
    "fig10": (1.5, 0.5, 19.62),
    "fig11a": (1.4, 29.43, 40.0),
}
CHAOTIC = (1.0, 30.0, 19.62)  # Figure 7
H_FD = 1e-4  # central-difference step on the plateau (see the step study)
REL_TOL = 0.01  # the 1 %
#: Per point, about three times the errors measured (README's gradient table: at most
#: 9.2e-4 at Fig. 9, 3.2e-3 at Fig. 10, 2.8e-4 at Fig. 11a).
POINT_TOL = {"fig9": 3e-3, "fig10": 1e-2, "fig11a": 1e-3}
#: A short protocol for the tests of the transformations (not of accuracy).
SHORT = {"t_end": 30.0, "t_transient": 20.0}


def exact_amplitude(params: R.Params, t_end: float = 120.0, t_transient: float = 60.0):
    """``A_i`` of the exact solution (the ``"A"`` of ``reference_indicators``, nominal only)."""
    sol = R.solve_exact(params, R.DEFAULT_Y0, t_end)
    ext = [sol.extrema(i, t_transient, t_end) for i in range(2)]
    return np.array([0.5 * (hi - lo) for lo, hi in ext])


def exact_fd(params: R.Params, name: str, h: float) -> np.ndarray:
    """Central finite difference of the exact amplitudes with respect to ``name``."""
    value = getattr(params, name)
    plus = exact_amplitude(dataclasses.replace(params, **{name: value + h}))
    minus = exact_amplitude(dataclasses.replace(params, **{name: value - h}))
    return (plus - minus) / (2 * h)


NAMES = ss.PARAMETER_NAMES  # v0, T01, T02, m1, m2, k1, k2, vstar1, vstar2


def _amps(p, **options):
    """``ss.amplitudes`` of the parameter vector ``p`` (the order of ``NAMES``)."""
    kw = dict(zip(NAMES[3:], p[3:], strict=True))
    return ss.amplitudes(p[0], p[1], p[2], **kw, **options)


@jax.jit
def jac9(p):
    """``(A, dA/dp)`` for all nine parameters, forward mode (compiled once)."""

    def f(q):
        a = _amps(q, adjoint="forward")
        return a, a

    jac, amp = jax.jacfwd(f, has_aux=True)(p)
    return amp, jac


def params9(point, **changes) -> jnp.ndarray:
    values = {**ss.DEFAULT_PARAMETERS, **dict(zip(NAMES[:3], point, strict=True)), **changes}
    return jnp.asarray([float(values[n]) for n in NAMES])


# --------------------------------------------------------------------------------------
# Accuracy against the exact reference
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(REGULAR))
def test_gradient_matches_exact_fd(name):
    point = REGULAR[name]
    params = R.Params(*point)
    ref = R.reference_indicators(params)
    assert not ref["chaotic"].any(), f"{name} must be regular for this test"
    amp, jac = jac9(params9(point))
    amp, jac = np.asarray(amp), np.asarray(jac)
    np.testing.assert_allclose(amp, ref["A"], rtol=1e-4)
    # v0, T01, T02 everywhere; the other six parameters at Figure 11a.
    wrt = NAMES if name == "fig11a" else NAMES[:3]
    fd = np.stack([exact_fd(params, p, H_FD) for p in wrt], axis=-1)
    rel = np.abs(jac[:, : len(wrt)] - fd) / np.abs(fd)
    assert np.all(rel < POINT_TOL[name]), f"{name}: jac\n{jac}\nfd\n{fd}\nrel\n{rel}"


def test_fd_step_plateau():
    """The central difference of the exact amplitude is flat in h (Figure 9 in v0;
    Figures 10 and 11a in T01 and T02, the cheap part of the slow step study)."""
    params = R.Params(*REGULAR["fig9"])
    fds = np.array([exact_fd(params, "v0", h) for h in (1e-3, 1e-4, 1e-5)])
    spread = np.abs(fds[1:] - fds[1]) / np.abs(fds[1])
    assert np.all(spread < 1e-4), fds
    np.testing.assert_allclose(fds[1], [0.2411015, -0.0644526], rtol=1e-5)  # issue: 0.24
    for name in ("fig10", "fig11a"):
        params = R.Params(*REGULAR[name])
        for p in ("T01", "T02"):
            fds = np.array([exact_fd(params, p, h) for h in (1e-4, 1e-5)])
            spread = np.abs(fds[1] - fds[0]) / np.abs(fds[0])
            assert np.all(spread < 1e-4), (name, p, fds)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REGULAR))
def test_fd_step_study(name):
    """Full study: for every parameter, FD over h = 1e-2 .. 1e-6 has a plateau."""
    params = R.Params(*REGULAR[name])
    hs = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
    for p in ("v0", "T01", "T02"):
        fds = np.array([exact_fd(params, p, h) for h in hs])
        plateau = fds[2:]  # h <= 1e-4
        spread = np.max(np.abs(plateau - fds[2]), axis=0) / np.abs(fds[2])
        assert np.all(spread < 1e-4), (name, p, fds)


def test_frictionless_analytic():
    """T01 = T02 = 0: a linear oscillator with a closed-form solution.

    ``A_i`` from the exact modal solution (its extrema located by Brent's method on the
    velocity); the derivatives with respect to ``m1, m2, k1, k2`` by central differences of
    that closed form; ``dA/dv0 = dA/dv*_i = 0`` exactly (no friction, the belt does not act).
    """
    base = {"m1": 4.0, "m2": 3.0, "k1": 11.77, "k2": 7.85}

    def closed_form(m1, m2, k1, k2):
        M = np.array(
            [
                [0, 1, 0, 0],
                [-(k1 + k2) / m1, 0, k2 / m1, 0],
                [0, 0, 0, 1],
                [k2 / m2, 0, -k2 / m2, 0],
            ]
        )
        lam, V = np.linalg.eig(M)
        c = np.linalg.solve(V, np.array(R.DEFAULT_Y0))

        def y(t):
            return np.real(V @ (c[:, None] * np.exp(np.outer(lam, np.atleast_1d(t)))))

        ts = np.linspace(60.0, 120.0, 12001)
        ys = y(ts)
        amps = []
        for i in range(2):
            x, v = ys[2 * i], ys[2 * i + 1]
            cand = [x[0], x[-1]]
            for j in np.nonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0]:
                r = scipy.optimize.brentq(
                    lambda t, i=i: y(t)[2 * i + 1, 0], ts[j], ts[j + 1], xtol=1e-14
                )
                cand.append(y(r)[2 * i, 0])
            amps.append(0.5 * (max(cand) - min(cand)))
        return np.array(amps)

    amp, jac = jac9(params9((2.5, 0.0, 0.0)))
    amp, jac = np.asarray(amp), np.asarray(jac)
    np.testing.assert_allclose(amp, closed_form(**base), rtol=1e-6)
    h = 1e-5
    for n in ("m1", "m2", "k1", "k2"):
        fd = (closed_form(**{**base, n: base[n] + h}) - closed_form(**{**base, n: base[n] - h})) / (
            2 * h
        )
        np.testing.assert_allclose(jac[:, NAMES.index(n)], fd, rtol=1e-4, err_msg=n)
    # No friction: the belt speed and v*_i do not act at all.
    for n in ("v0", "vstar1", "vstar2"):
        np.testing.assert_array_equal(jac[:, NAMES.index(n)], 0.0)


# --------------------------------------------------------------------------------------
# Transformations
# --------------------------------------------------------------------------------------


@jax.jit
@jax.vmap
@eqx.debug.assert_max_traces(max_traces=1)
def batched_grad(p):
    """jit(vmap(grad)) of A_1 + A_2 w.r.t. all nine parameters, reverse mode, SHORT."""
    return jax.grad(lambda q: _amps(q, **SHORT).sum())(p)


def test_jit_grad_vmap_together():
    """jit + vmap + grad (reverse mode) against the exact FD on the short protocol."""
    points = [REGULAR["fig9"], REGULAR["fig11a"]]
    g = np.asarray(batched_grad(jnp.stack([params9(pt) for pt in points])))
    assert g.shape == (2, 9) and g.dtype == np.float64 and np.all(np.isfinite(g))
    for k, pt in enumerate(points):
        params = R.Params(*pt)
        for p in ("v0", "T01", "T02"):
            value = getattr(params, p)
            plus = exact_amplitude(dataclasses.replace(params, **{p: value + H_FD}), 30.0, 20.0)
            minus = exact_amplitude(dataclasses.replace(params, **{p: value - H_FD}), 30.0, 20.0)
            fd = float(np.sum(plus - minus) / (2 * H_FD))
            j = NAMES.index(p)
            assert abs(g[k, j] - fd) <= REL_TOL * abs(fd), (pt, p, g[k, j], fd)


def test_no_recompilation_across_parameters():
    """New parameter values (of the same shape) reuse the compiled batched_grad."""
    for points in ([REGULAR["fig10"], (2.0, 10.0, 5.0)], [(3.0, 20.0, 19.62), (0.5, 0.0, 0.0)]):
        g = batched_grad(jnp.stack([params9(pt) for pt in points]))
        assert g.shape == (2, 9) and np.all(np.isfinite(np.asarray(g)))


def test_softmax_variant():
    """The smooth variant: below the amplitude by at most tau log N, gradient close."""
    tau = 1e-3
    soft = jax.jit(
        jax.value_and_grad(
            lambda v: ss.amplitudes(v, 30.0, 19.62, measure="softmax", softness=tau, **SHORT)[0]
        )
    )
    value, grad = soft(2.5)
    params = R.Params(*REGULAR["fig9"])
    exact = exact_amplitude(params, 30.0, 20.0)[0]
    n = round((SHORT["t_end"] - SHORT["t_transient"]) / 0.01) + 1
    assert exact - tau * np.log(n) <= float(value) <= exact + 1e-6
    plus = exact_amplitude(dataclasses.replace(params, v0=2.5 + H_FD), 30.0, 20.0)[0]
    minus = exact_amplitude(dataclasses.replace(params, v0=2.5 - H_FD), 30.0, 20.0)[0]
    fd = (plus - minus) / (2 * H_FD)
    np.testing.assert_allclose(float(grad), fd, rtol=0.05)


# --------------------------------------------------------------------------------------
# Usability: a gradient-based search, and the sensitivity map
# --------------------------------------------------------------------------------------


def test_newton_search_for_target_amplitude():
    """Newton on A_1(v0) = target near Figure 9, checked with the exact forward map."""
    target = 1.40  # A_1(2.5) = 1.3795, dA_1/dv0 = 0.241: the root is near v0 = 2.585
    T01, T02 = REGULAR["fig9"][1:]
    v0 = 2.5
    for _ in range(4):
        amp, jac = jac9(params9((v0, T01, T02)))
        step = float((amp[0] - target) / jac[0, 0])
        v0 -= step
        if abs(step) < 1e-6:
            break
    exact = R.reference_indicators(R.Params(v0, T01, T02))
    assert not exact["chaotic"].any()
    assert abs(exact["A"][0] - target) < 2e-4, (v0, exact["A"])


def _reference_classification(v0s, T01, T02) -> xr.Dataset:
    """A classify_grid-like Dataset (``chaotic``, ``status``) from the exact reference."""
    chaotic = np.array([R.reference_indicators(R.Params(v, T01, T02))["chaotic"] for v in v0s])
    return xr.Dataset(
        {
            "chaotic": (("v0", "oscillator"), chaotic.astype(np.int8), {"units": "1"}),
            "status": (("v0",), np.zeros(len(v0s), np.int8), {"units": "1"}),
        },
        coords={"v0": v0s, "oscillator": [1, 2]},
    )


def test_sensitivity_map_flags_chaos():
    v0 = np.array([CHAOTIC[0], REGULAR["fig9"][0]])  # Figure 7 (chaotic), Figure 9
    cls = _reference_classification(v0, 30.0, 19.62)
    np.testing.assert_array_equal(cls.chaotic.values, [[1, 1], [0, 0]])
    ds = ss.sensitivity_map(v0=v0, T01=30.0, T02=19.62, wrt=("v0", "T01"), classification=cls)
    assert isinstance(ds, xr.Dataset)
    assert dict(ds.sizes) == {"v0": 2, "oscillator": 2}
    np.testing.assert_array_equal(ds.oscillator.values, [1, 2])
    for name in ds.variables:
        assert "long_name" in ds[name].attrs and "units" in ds[name].attrs, name
    assert ds.d_amplitude_d_v0.attrs["units"] == "s"
    assert ds.d_amplitude_d_T01.attrs["units"] == "m N-1"
    np.testing.assert_array_equal(ds.status.values, [0, 0])  # the smoothed solves
    assert ds.status.attrs["flag_meanings"].split() == list(ss.STATUS_MEANINGS)
    np.testing.assert_array_equal(ds.chaotic.values, [[1, 1], [0, 0]])
    for var in ("d_amplitude_d_v0", "d_amplitude_d_T01"):
        d = ds[var].values
        assert np.all(np.isnan(d[0])) and np.all(np.isfinite(d[1])), var
    fd = exact_fd(R.Params(*REGULAR["fig9"]), "v0", H_FD)
    np.testing.assert_allclose(ds.d_amplitude_d_v0.values[1], fd, rtol=REL_TOL)
    assert np.all(np.isfinite(ds.amplitude.values))


def test_sensitivity_map_default_classification():
    """Without ``classification`` the map runs classify_grid on the same grid (the map's
    program is the one of test_sensitivity_map_flags_chaos)."""
    v0 = np.array([CHAOTIC[0], REGULAR["fig9"][0]])
    ds = ss.sensitivity_map(v0=v0, T01=30.0, T02=19.62, wrt=("v0", "T01"))
    assert np.isnan(ds.d_amplitude_d_v0.values[0]).all()
    assert np.isfinite(ds.d_amplitude_d_T01.values[1]).all()
    np.testing.assert_array_equal(ds.chaotic.values, [[1, 1], [0, 0]])


# --------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t_transient": 130.0}, "t_transient"),
        ({"smoothing": 0.0}, "smoothing"),
        ({"smoothing": 2.0}, "smoothing"),
        ({"adjoint": "backsolve"}, "adjoint"),
        ({"measure": "mean"}, "measure"),
        ({"dt_sample": 100.0}, "dt_sample"),
        ({"max_steps": 0}, "max_steps"),
        ({"m1": -1.0}, "m1"),
        ({"y0": (0.0, 0.0)}, "y0"),
        ({"throw": 1}, "throw"),
    ],
)
def test_invalid_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ss.amplitudes(2.5, 30.0, 19.62, **kwargs)


def test_float32_refused():
    with jax.enable_x64(False), pytest.raises(ValueError, match="float64"):
        ss.amplitudes(2.5, 30.0, 19.62)


def test_a_tolerance_below_float64_resolution_is_refused():
    with pytest.raises(ValueError, match="below the resolution of float64"):
        ss.amplitudes(2.5, 30.0, 19.62, rtol=1e-20)


def test_invalid_vector_parameter():
    with pytest.raises(ValueError, match="v0"):
        ss.amplitudes(np.array([1.0, 2.0]), 30.0, 19.62)
    with pytest.raises(ValueError, match="wrt"):
        ss.sensitivity_map(v0=np.array([1.0]), wrt=("x1",))
    with pytest.raises(ValueError, match="wrt"):
        ss.sensitivity_map(v0=np.array([1.0]), wrt=3)


def test_amplitudes_trace_once_across_protocols_and_tolerances(monkeypatch):
    """Another time window of as many samples, smoothing, tolerance or softness traces
    nothing new (they were static: each value compiled the implicit solve anew), and the
    values still follow them (a damped oscillator's windows one period apart)."""
    import stickslip_jax.api._amplitudes as module
    from stickslip_jax import models

    counted = eqx.debug.assert_max_traces(module.amplitudes_and_status, max_traces=1)
    monkeypatch.setattr(module, "amplitudes_and_status", counted)
    # A damped mass without friction: x = A e^{-t/4} sin(w t + phi), w = sqrt(15) / 4;
    # a window one period T = 2 pi / w later has its amplitude times e^{-T/4}, exactly.
    system = models.SingleMassBelt(c=0.5, friction=models.Coulomb(static=0.0, kinetic=0.0))
    period = 2 * np.pi / (np.sqrt(15.0) / 4)
    changes = ({}, {"smoothing": 2e-5, "rtol": 1e-9, "atol": 1e-9}, {"softness": 2e-3})
    values = []
    with jax.enable_x64(True):
        for j, change in enumerate(changes):
            window = {"t_transient": 1.0 + j * period, "t_end": 8.0 + j * period}
            amp = ss.amplitudes(0.3, system=system, y0=(0.0, 0.25), **window, **change)
            values.append(float(amp[0]))
    np.testing.assert_allclose(np.divide(values[1:], values[:-1]), np.exp(-period / 4), rtol=1e-6)


# --------------------------------------------------------------------------------------
# The sensitivity map's classification argument and its batches
# --------------------------------------------------------------------------------------

#: A one-mass Stribeck oscillator and a short protocol for the map's bookkeeping tests.
MAP_SHORT = {"t_end": 4.0, "t_transient": 2.0}


def _stribeck():
    from stickslip_jax import models

    return models.SingleMassBelt(friction=models.Stribeck(static=1.0, kinetic=0.5, v_s=0.1))


def test_sensitivity_map_checks_classification():
    """A classification of another system, parameter value or protocol is refused by
    name, before any solve of the map (the map's own kernel never runs here)."""
    from stickslip_jax import models

    stribeck = _stribeck()
    v0 = np.array([0.3, 0.6])

    def classify(system=stribeck, **changes):
        options = {"v0": v0, **MAP_SHORT, "chunk_size": 8, **changes}
        return ss.classify_grid(system, **options)

    def refused(classification, match, system=stribeck, **changes):
        options = {"v0": v0, "wrt": "v_s", **MAP_SHORT, **changes}
        with pytest.raises(ValueError, match=match):
            ss.sensitivity_map(system=system, classification=classification, **options)

    good = classify()
    assert float(good.kinetic) == 0.5 and good.attrs["system"] == "SingleMassBelt"
    # Another fixed parameter value, another protocol (time window, initial state).
    refused(classify(kinetic=0.9), r"kinetic = 0\.9, the map at kinetic = 0\.5")
    refused(good, r"kinetic = 0\.5, the map at kinetic = 0\.4", kinetic=0.4)
    refused(classify(t_end=3.0), r"t_end = 3\.0, the map with t_end = 4\.0")
    refused(good, r"t_transient = 2\.0, the map with t_transient = 1\.0", t_transient=1.0)
    refused(good, r"y0 = \[0\.0, 0\.0\], the map with y0 = \[0\.1, 0\.0\]", y0=(0.1, 0.0))
    # Another system: the paper's two masses; the same class with another friction law.
    paper = models.TwoMassBelt()
    refused(good, "of a SingleMassBelt, the map's system is a TwoMassBelt", paper, wrt="v0")
    coulomb = models.SingleMassBelt(friction=models.Coulomb(static=1.0, kinetic=0.5))
    refused(
        good,
        r"parameters \['v_s', 'viscous'\] that the map's SingleMassBelt lacks",
        coulomb,
        wrt="v0",
    )
    # Without its attributes (a hand-made Dataset): the coordinates still decide.
    bare = good[["chaotic", "status"]].drop_attrs()
    refused(bare.assign_coords(kinetic=0.9), r"kinetic = 0\.9, the map at kinetic = 0\.5")
    two = bare.isel(oscillator=[0, 0]).assign_coords(oscillator=[1, 2])
    refused(two, r"has 2 oscillator\(s\).*SingleMassBelt has 1")
    refused(bare.assign_coords(v0=[0.3, 0.7]), "`v0` axis differs")
    # Not a classification: a sensitivity map's Dataset (its status is the smooth solve's).
    refused(good.assign_attrs(title="stickslip_jax sensitivity_map"), "sensitivity_map")


def test_sensitivity_map_compiles_once_across_grid_sizes(monkeypatch):
    """Grids of 2 and 3 points share one compiled kernel (batches padded to a power of
    two, as classify_grid's chunks), and a point's values do not depend on its batch:
    the same points in another position, with other padding, agree bit for bit."""
    import stickslip_jax.api._sensitivity as module

    counted = eqx.debug.assert_max_traces(module.amplitudes_and_status, max_traces=1)
    monkeypatch.setattr(module, "amplitudes_and_status", counted)
    stribeck = _stribeck()

    def regular(v0s):  # a classification that calls every point regular
        return xr.Dataset(
            {
                "chaotic": (("v0", "oscillator"), np.zeros((len(v0s), 1), np.int8)),
                "status": (("v0",), np.zeros(len(v0s), np.int8)),
            },
            coords={"v0": v0s, "oscillator": [1]},
        )

    maps = {}
    grids = ([0.3, 0.6], [0.2, 0.3, 0.6], [0.2, 0.3, 0.4, 0.5, 0.6], np.arange(4, 14) / 20)
    for v0s in grids:
        v0s = np.array(v0s)
        if len(v0s) == 10:  # in batches of at most 8 points: two batches of one shape
            monkeypatch.setattr(module, "default_max_chunk_points", lambda: 8)
        maps[len(v0s)] = ss.sensitivity_map(
            system=stribeck, v0=v0s, wrt="v0", classification=regular(v0s), **MAP_SHORT
        )
    for n in (3, 5, 10):
        for var in ("amplitude", "d_amplitude_d_v0", "status"):
            np.testing.assert_array_equal(
                maps[n][var].sel(v0=[0.3, 0.6]).values, maps[2][var].values, err_msg=var
            )
    np.testing.assert_array_equal(maps[10].amplitude.sel(v0=maps[5].v0), maps[5].amplitude)
    assert np.all(np.isfinite(maps[10].d_amplitude_d_v0.values))
    # Different points give different values (the batches are not one point repeated).
    assert len(np.unique(maps[10].amplitude.values)) == 10
