"""Every capability on systems other than the paper's: a single mass, chains of blocks,
decoupled masses. References are analytic (the Coulomb stick-slip cycle) or the exact
event-driven solution of ``stickslip_jax.testing``, never the code under test."""

import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, testing as T

#: A chain with velocity-weakening friction: chaotic at slow belt speeds, periodic at
#: fast ones (the exact reference agrees, see below).
CHAIN_LAW = models.InverseVelocity(static=1.0, delta=1.0)
CHAIN_REGULAR = {3: (1.2, 1.6), 5: (1.4, 1.8)}
CHAIN_CHAOTIC = {3: (0.2,), 5: (0.3,)}


def _chain(n):
    return models.SpringBlockChain(n, friction=CHAIN_LAW)


@pytest.mark.parametrize("v0", [0.1, pytest.param(0.3, marks=pytest.mark.slow), 0.8])
def test_coulomb_single_mass_limit_cycle(v0):
    """The analytic stick-slip cycle (static 1 > kinetic 0.4): amplitude, stick time and
    period within 1e-4, at three belt speeds."""
    law = models.Coulomb(static=1.0, kinetic=0.4)
    system = models.SingleMassBelt(m=1.5, k=2.0, friction=law)
    cycle = T.coulomb_limit_cycle(1.5, 2.0, 1.0, 0.4, v0)
    # Started stuck (on the belt, held): the stick-slip cycle from the first break-away.
    # (Undamped slip is conservative: from rest at a fast belt the mass may instead
    # oscillate on a pure-slip orbit that never reaches the belt speed.)
    start = {"y0": (0.0, v0), "t_end": 240.0, "t_transient": 120.0}
    ds = ss.classify_grid(system, v0=v0, **start)
    assert int(ds.status) == 0
    np.testing.assert_allclose(ds.amplitude.values.ravel(), cycle["amplitude"], rtol=1e-4)
    np.testing.assert_allclose(ds.max_stick_time.values.ravel(), cycle["stick_time"], rtol=1e-4)
    assert int(ds.chaotic.sum()) == 0
    # The period from the upward crossings of the cycle's centre in a sampled window.
    tr = ss.simulate(system, v0=v0, **start, ts=np.linspace(120.0, 240.0, 240_001))
    x = tr.position.values[0] - 0.5 * (cycle["x_max"] + cycle["x_min"])
    t = tr.time.values
    up = np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]
    crossings = t[up] - x[up] * (t[up + 1] - t[up]) / (x[up + 1] - x[up])
    assert len(crossings) >= 3
    np.testing.assert_allclose(np.diff(crossings), cycle["period"], rtol=1e-4)


def test_decoupled_paper_system_is_two_single_masses():
    """``k2 = 0``: mass 1 on the wall spring and mass 2 without any spring are the
    independent single-mass systems."""
    v0 = np.array([1.5, 2.5])
    paper = ss.classify_grid(models.TwoMassBelt(k2=0.0), v0=v0, T01=30.0, T02=19.62)
    one = models.SingleMassBelt(m=4.0, k=11.77, friction=models.CubicFriction(30.0, 4.0))
    two = models.SingleMassBelt(m=3.0, k=0.0, friction=models.CubicFriction(19.62, 3.0))
    for i, system in enumerate((one, two)):
        ds = ss.classify_grid(system, v0=v0, y0=(0.01, 0.5))
        # Two solves with their own step sequences, each within the README's accuracy of
        # the exact solution (amplitudes 1.5e-4 relative, stick times 3e-4 s).
        tolerances = {"amplitude": (3e-4, 0), "max_stick_time": (0, 6e-4)}
        tolerances["stick_fraction"] = (0, 6e-4 * 30 / 60)
        for name, (rtol, atol) in tolerances.items():
            np.testing.assert_allclose(
                paper[name].isel(oscillator=i).values,
                ds[name].isel(oscillator=0).values,
                rtol=rtol,
                atol=atol,
                err_msg=name,
            )
        for name in ("stick_count", "stick_class", "brief_stick", "chaotic"):
            np.testing.assert_array_equal(
                paper[name].isel(oscillator=i).values, ds[name].isel(oscillator=0).values
            )
    # Mass 2 has no spring: stuck once, it rides the belt for the whole window.
    np.testing.assert_allclose(paper.amplitude.isel(oscillator=1).values, v0 * 30.0, rtol=1e-9)


def test_chain_of_two_is_the_paper_system(paper_points):
    points = [paper_points[k] for k in ("fig9", "fig10", "fig11a", "fig7")]
    for v0, t01, t02 in points:
        chain = models.SpringBlockChain(
            2,
            m=(4.0, 3.0),
            k_p=(11.77, 0.0),
            k_c=7.85,
            friction=(models.CubicFriction(t01, 4.0), models.CubicFriction(t02, 3.0)),
        )
        a = ss.classify_grid(chain, v0=np.array([v0]), y0=ss.DEFAULT_Y0)
        b = ss.classify_grid(v0=np.array([v0]), T01=t01, T02=t02)
        np.testing.assert_array_equal(a.chaotic.values, b.chaotic.values)
        if not b.chaotic.values.any():
            # The same equations in another order of operations: the rounding differs,
            # so do the step sequences; each within the README's accuracy of the exact
            # solution (amplitudes 1.5e-4 relative, stick times 3e-4 s).
            np.testing.assert_allclose(a.amplitude.values, b.amplitude.values, rtol=3e-4)
            np.testing.assert_allclose(a.max_stick_time.values, b.max_stick_time.values, atol=6e-4)
            np.testing.assert_array_equal(a.stick_class.values, b.stick_class.values)


@pytest.mark.parametrize(
    "n", [3, pytest.param(5, marks=pytest.mark.slow)]
)  # 5: its own compilation
def test_chains_against_the_exact_solution(n):
    """Regular points: amplitudes, stick times, counts and classes; chaotic points: the
    twin test's flags, all against the exact event-driven solution."""
    regular, chaotic = CHAIN_REGULAR[n], CHAIN_CHAOTIC[n]
    ds = ss.classify_grid(_chain(n), v0=np.array([*chaotic, *regular]))
    assert dict(ds.sizes) == {"v0": len(chaotic) + len(regular), "oscillator": n}
    assert (ds.status == 0).all()
    for v0 in (*chaotic, *regular):
        ref = T.reference_indicators(models.with_parameters(_chain(n), {"v0": v0}))
        ours = ds.sel(v0=v0)
        np.testing.assert_array_equal(ours.chaotic.values, ref["chaotic"])
        if v0 in regular:
            assert not ref["chaotic"].any()
            np.testing.assert_allclose(ours.amplitude.values, ref["A"], rtol=1e-4)
            np.testing.assert_allclose(ours.max_stick_time.values, ref["max_stick_time"], atol=5e-4)
            np.testing.assert_allclose(ours.divergence.values, ref["D"], rtol=0.05, atol=1e-3)
            np.testing.assert_array_equal(ours.stick_count.values, ref["stick_count"])
            np.testing.assert_array_equal(ours.stick_class.values, ref["stick_class"])
            np.testing.assert_array_equal(ours.brief_stick.values, ref["brief_stick"])
        else:
            assert ref["chaotic"].all() and bool(ours.hyperchaotic)


def test_chain_lyapunov_separates_chaos_from_periodic_motion():
    ds = ss.classify_grid(_chain(3), v0=np.array([0.2, 1.2]), indicators=("twin", "lyapunov"))
    chaotic, regular = ds.lyapunov.values
    assert chaotic > 0.03  # exact over 500 s: 0.057 s-1 (and the test below)
    assert abs(regular) < 0.01


@pytest.mark.slow
def test_chain_lyapunov_against_the_exact_flow():
    """The 3-block chain's 200 s exponents on 40 belt speeds ``0.15 .. 0.21`` against
    Benettin's method on the exact flow at the same speeds: their means within 10 %
    (measured 0.0603 against 0.0624 s-1; on 120 speeds 0.0629 against 0.0611).

    One trajectory's exponent is no reference here: the chain is transiently chaotic at
    many of these speeds (a trajectory falls onto a periodic orbit after hundreds or
    thousands of seconds, at a time that depends on every rounding), so two accurate
    solutions' exponents over 1000-3000 s differ by up to 3x (at ``v0 = 0.16`` the exact
    flow renormalised every 1 s and every 10 s: 0.028 and 0.082 s-1 over 3000 s).
    The mean over many speeds is settled (the paired differences' standard error is 6 %
    of it at 40 speeds): a bias of the smoothed and projected flow of 20 % would fail."""
    v0 = np.round(np.linspace(0.15, 0.21, 40), 6)
    ds = ss.classify_grid(_chain(3), v0=v0, indicators=(ss.LyapunovExponent(time=260.0),))
    assert (ds.lyapunov_status == 0).all()
    exact = [
        T.benettin_exponent(models.with_parameters(_chain(3), {"v0": v}), None, 200.0) for v in v0
    ]
    ratio = float(ds.lyapunov.mean()) / np.mean(exact)
    assert abs(ratio - 1) < 0.1, ratio


def test_other_laws_and_forcing_run_everywhere(tmp_path):
    """Stribeck, inverse-velocity and a forced single mass through classify_grid (all
    indicators), a store, simulate and the gradients."""
    forced = models.SingleMassBelt(
        friction=models.Stribeck(static=1.0, kinetic=0.5, v_s=0.2, viscous=0.05),
        forces=models.HarmonicForcing(F=0.1, Omega=1.3),
    )
    kw = {
        "v0": np.array([0.3, 0.6]),
        "t_end": 60.0,
        "t_transient": 30.0,
        "indicators": ("twin", "orbit", "lyapunov", "zero_one"),
    }
    ds = ss.classify_grid(forced, **kw)
    assert (ds.status == 0).all() and ds.sizes["oscillator"] == 1
    stored = ss.classify_grid(forced, **kw, store=tmp_path / "s")
    combined = ss.combine_store(tmp_path / "s")
    for name in ds.data_vars:
        np.testing.assert_array_equal(stored[name].values, ds[name].values, err_msg=name)
        np.testing.assert_array_equal(combined[name].values, ds[name].values, err_msg=name)
    assert combined.oscillator.values.tolist() == [1]
    tr = ss.simulate(forced, v0=0.3, t_end=10.0, dt_save=0.1)
    assert tr.position.shape == (1, 101)
    ref = T.solve_exact(*T.exact_system(models.with_parameters(forced, {"v0": 0.3})), 10.0)
    np.testing.assert_allclose(tr.position.values[0], ref.sample(tr.time.values)[:, 0], atol=1e-4)


def test_gradients_of_the_coulomb_cycle_are_analytic(monkeypatch):
    """``jax.grad`` of the amplitude of the Coulomb oscillator (static 1 > kinetic 0.4):
    ``A = sqrt(((F_s - F_k) / k)^2 + m v0^2 / k)`` on the stick-slip cycle, at two
    masses and belt speeds. ``amplitudes`` called eagerly (as under a plain
    ``jax.grad``) is one compiled program: another value, by argument or in the system,
    traces nothing new."""
    import equinox as eqx
    import jax

    import stickslip_jax.api._amplitudes as module

    counted = eqx.debug.assert_max_traces(module.amplitudes_and_status, max_traces=1)
    monkeypatch.setattr(module, "amplitudes_and_status", counted)
    k, fs, fk = 2.0, 1.0, 0.4
    for m, v0 in ((1.5, 0.3), (1.25, 0.4)):
        system = models.SingleMassBelt(m=m, k=k, friction=models.Coulomb(static=fs, kinetic=fk))
        radius = np.sqrt(((fs - fk) / k) ** 2 + m * v0**2 / k)
        start = {"y0": (0.0, v0), "t_end": 30.0, "t_transient": 15.0}  # on the cycle at once
        with jax.enable_x64(True):
            grads = jax.grad(
                lambda v, kin, s=system, y=start: ss.amplitudes(v, system=s, kinetic=kin, **y)[0],
                (0, 1),
            )(v0, fk)
            value = ss.amplitudes(v0, system=system, **start)
        np.testing.assert_allclose(float(value[0]), radius, rtol=1e-4)
        np.testing.assert_allclose(float(grads[0]), m * v0 / k / radius, rtol=1e-3)
        np.testing.assert_allclose(float(grads[1]), -(fs - fk) / k**2 / radius, rtol=1e-3)
    # A traced kinetic force above the static one is refused as a concrete one is.
    with jax.enable_x64(True), pytest.raises(Exception, match="`kinetic` must not exceed"):
        jax.grad(lambda kin: ss.amplitudes(v0, system=system, kinetic=kin, **start)[0])(1.2)


def test_a_frictionless_contact_has_amplitudes_and_gradients():
    """``Coulomb(static=0, kinetic=0)`` (a frictionless contact) under forcing: the
    amplitude and ``dA/dF`` of the smooth path against the exact solution (its plateau
    switch divided 0 by 0 and gave NaN)."""
    import jax

    law = models.Coulomb(static=0.0, kinetic=0.0)
    forcing = models.HarmonicForcing(F=0.3, Omega=0.8)
    system = models.SingleMassBelt(k=1.0, c=0.1, friction=law, forces=forcing)
    window = {"t_end": 40.0, "t_transient": 20.0}

    def exact(F):
        return T.reference_indicators(models.with_parameters(system, {"F": F}), **window)["A"]

    amplitude = ss.amplitudes(system=system, **window)
    np.testing.assert_allclose(np.asarray(amplitude), exact(0.3), rtol=1e-6)
    grad = jax.grad(lambda F: ss.amplitudes(F=F, system=system, **window)[0])(0.3)
    h = 1e-4
    np.testing.assert_allclose(
        float(grad), (exact(0.3 + h) - exact(0.3 - h))[0] / (2 * h), rtol=1e-4
    )


def test_a_narrow_smoothing_keeps_the_chain_gradients():
    """``smoothing=1e-6`` alone (the tolerance follows it down to 1e-11): ``dA/dv0`` of
    a 3-block chain against central differences of the exact solution (at the fixed
    1e-10 the sensitivities through the layer were 2-11 % off, with the amplitude
    right)."""
    import jax

    chain = _chain(3)
    window = {"t_end": 40.0, "t_transient": 20.0}

    def exact(v0):
        return T.reference_indicators(models.with_parameters(chain, {"v0": v0}), **window)["A"]

    h = 1e-5
    fd = (exact(1.2 + h) - exact(1.2 - h)) / (2 * h)
    grad = jax.jacfwd(
        lambda v: ss.amplitudes(v, system=chain, smoothing=1e-6, adjoint="forward", **window)
    )(1.2)
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-2)


def test_stribeck_sensitivity_against_exact_differences():
    """``dA/dv_s`` of a Stribeck oscillator by forward mode (``sensitivity_map``) against
    central differences of the exact solution."""
    system = models.SingleMassBelt(friction=models.Stribeck(static=1.0, kinetic=0.5, v_s=0.2))
    v0, v_s, h = 0.3, 0.2, 1e-4
    ds = ss.sensitivity_map(system=system, v0=np.array([v0]), v_s=v_s, wrt=("v0", "v_s"))
    assert int(ds.status.values[0]) == 0
    for name in ("v0", "v_s"):
        amps = []
        for sign in (1, -1):
            values = {"v0": v0, "v_s": v_s}
            values[name] += sign * h
            amps.append(T.reference_indicators(models.with_parameters(system, values))["A"][0])
        fd = (amps[0] - amps[1]) / (2 * h)
        np.testing.assert_allclose(
            float(ds[f"d_amplitude_d_{name}"].values.ravel()[0]), fd, rtol=5e-3
        )


@pytest.mark.slow  # 28 s; the paper's system has the same check by default (test_gradients.py)
def test_chain_sensitivity_map_flags_chaos():
    ds = ss.sensitivity_map(system=_chain(3), v0=np.array([0.2, 1.6]), wrt="k_c")
    assert dict(ds.sizes) == {"v0": 2, "oscillator": 3}
    np.testing.assert_array_equal(ds.chaotic.values.any(-1), [True, False])
    assert np.isnan(ds.d_amplitude_d_k_c.values[0]).all()
    assert np.isfinite(ds.d_amplitude_d_k_c.values[1]).all()
    assert ds.d_amplitude_d_k_c.attrs["units"] == "m2 N-1"
