"""The twin ensemble (issue 17): chaos as a probability over ``n_twins`` twins in seeded
directions, against the exact event-driven reference's own ensembles (same offsets).

Reference values come from ``stickslip_jax.testing.reference_ensemble`` (exact solves of
every twin), from the analytic stiffness of the built-in systems and from points whose
nature the exact reference settles (periodic: every twin regular; strongly chaotic:
every twin chaotic) -- never from the code under test.
"""

import math

import jax
import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, testing as reference
from stickslip_jax.indicators import natural_frequencies, resolve_indicators

ALPHA = 1.0 / 3.0
ENSEMBLE = ss.EnsembleTest(n_twins=8)
#: Two chaos-free and two strongly chaotic points in one 2 x 2 grid: (1.0, 25) is
#: strongly chaotic (Lyapunov exponent about 0.15 s-1), (2.5, 30) is Figure 9's
#: periodic stick-slip (exact D = 0.005), (1.0, 30) Figure 7 (chaotic).
GRID = {"v0": np.array([1.0, 2.5]), "T01": np.array([25.0, 30.0]), "T02": 19.62}
FIG11B = (1.4, 29.43, 34.0)
VARIABLES = ("chaos_probability", "chaos_probability_error", "divergence_median")


def _classify(system=None, **kw):
    args = () if system is None else (system,)
    return ss.classify_grid(*args, indicators=("twin", ENSEMBLE), **kw)


@pytest.fixture(scope="module")
def grid():
    return _classify(**GRID)


def test_directions_are_seeded_unit_vectors():
    d = ss.ensemble_directions(3, 16, 2)
    assert d.shape == (16, 2, 2)
    np.testing.assert_allclose(np.hypot(d[..., 0], d[..., 1]), 1.0, rtol=1e-15)
    np.testing.assert_array_equal(d, ss.ensemble_directions(3, 16, 2))
    np.testing.assert_array_equal(d[:4], ss.ensemble_directions(3, 4, 2))  # nested
    assert not np.array_equal(d, ss.ensemble_directions(4, 16, 2))
    # spread over the circle, not along one line
    theta = np.arctan2(d[..., 1], d[..., 0])
    assert np.ptp(theta) > math.pi
    with pytest.raises(ValueError, match="n_twins"):
        ss.ensemble_directions(0, 0, 2)


def test_natural_frequencies_are_the_stiffness_diagonal():
    jax.config.update("jax_enable_x64", True)
    q0 = jax.numpy.zeros(4)
    paper = models.TwoMassBelt()
    want = [math.sqrt((11.77 + 7.85) / 4.0), math.sqrt(7.85 / 3.0)]
    np.testing.assert_allclose(natural_frequencies(paper, q0), want, rtol=1e-14)
    single = models.SingleMassBelt(m=2.0, k=0.0)  # no spring: 1 s-1
    np.testing.assert_array_equal(natural_frequencies(single, jax.numpy.zeros(2)), [1.0])
    chain = models.SpringBlockChain(3)
    exact = reference.exact_system(chain)[0]
    omega = np.sqrt(np.diag(exact.stiffness) / exact.masses)
    np.testing.assert_allclose(natural_frequencies(chain, jax.numpy.zeros(6)), omega, rtol=1e-14)


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"n_twins": 0}, "n_twins"),
        ({"n_twins": 2.0}, "n_twins"),
        ({"seed": -1}, "seed"),
        ({"p_regular": 0.6, "p_chaotic": 0.5}, "p_regular"),
        ({"p_chaotic": 1.5}, "p_chaotic"),
        ({"velocity_scale": -1.0}, "velocity_scale"),
    ],
)
def test_options_are_checked_before_tracing(options, match):
    with pytest.raises(ValueError, match=match):
        resolve_indicators(
            ss.EnsembleTest(**options), t_transient=60.0, t_end=120.0, dtype=np.float64
        )


def test_periodic_is_zero_and_strong_chaos_is_one(grid):
    ok = grid.status == 0
    assert bool(ok.all()) and bool((grid.ensemble_status == 0).all())
    p = grid.chaos_probability
    np.testing.assert_array_equal(p.sel(v0=2.5, T01=30.0), [0.0, 0.0])  # Figure 9
    np.testing.assert_array_equal(p.sel(v0=1.0, T01=25.0), [1.0, 1.0])
    np.testing.assert_array_equal(grid.chaos_verdict.sel(v0=2.5, T01=30.0), [0, 0])
    np.testing.assert_array_equal(grid.chaos_verdict.sel(v0=1.0, T01=25.0), [2, 2])
    np.testing.assert_allclose(
        grid.chaos_probability_error, np.sqrt(p * (1 - p) / 8), rtol=1e-15, atol=0
    )
    # Figure 9: every twin's divergence is the size of the perturbation, far below alpha
    assert float(grid.divergence_median.sel(v0=2.5, T01=30.0).max()) < 0.02
    assert float(grid.divergence_median.sel(v0=1.0, T01=25.0).min()) > ALPHA


def test_dataset_contract(grid):
    for name in (*VARIABLES, "chaos_verdict"):
        assert grid[name].dims == ("v0", "T01", "oscillator"), name
        assert {"long_name", "units"} <= set(grid[name].attrs), name
    assert grid.chaos_verdict.dtype == np.int8
    np.testing.assert_array_equal(grid.chaos_verdict.attrs["flag_values"], [0, 1, 2])
    assert grid.chaos_verdict.attrs["flag_meanings"] == "regular uncertain chaotic"
    assert grid.ensemble_status.dims == ("v0", "T01")
    assert grid.attrs["indicators"] == "twin,ensemble"
    assert grid.attrs["ensemble_n_twins"] == 8 and grid.attrs["ensemble_seed"] == 0
    assert grid.attrs["ensemble_velocity_scale"] == "natural"
    assert grid.attrs["ensemble_p_regular"] == 0.1


@pytest.mark.slow  # 17 s; the two-device invariance is in tests/test_sharding.py
def test_same_seed_same_dataset_in_any_order_and_batch(grid):
    """Bit for bit: the point order and the batch do not change a point's ensemble."""
    flipped = _classify(v0=GRID["v0"][::-1], T01=GRID["T01"][::-1], T02=19.62)
    alone = _classify(v0=np.array([1.0]), T01=np.array([30.0]), T02=19.62)  # padded chunk
    for name in (*VARIABLES, "chaos_verdict", "ensemble_status"):
        np.testing.assert_array_equal(flipped[name].sel(v0=GRID["v0"], T01=GRID["T01"]), grid[name])
        np.testing.assert_array_equal(alone[name].values[0, 0], grid[name].sel(v0=1.0, T01=30.0))


def test_borderline_point_agrees_with_the_exact_ensemble():
    """Figure 11b (exact D1 = 0.315, just below alpha): a coin toss for one twin; the
    ensemble's probability agrees with the exact reference's for the same offsets."""
    v0, t01, t02 = FIG11B
    ds = _classify(v0=np.array([v0]), T01=np.array([t01]), T02=t02)
    ref = reference.reference_ensemble(
        models.TwoMassBelt(v0=v0, T01=t01, T02=t02), ss.ensemble_directions(0, 8, 2)
    )
    p = ds.chaos_probability.values.ravel()
    sigma = np.sqrt((p * (1 - p) + ref["probability"] * (1 - ref["probability"])) / 8)
    assert np.all(np.abs(p - ref["probability"]) <= 2 * sigma + 1e-12), (p, ref["probability"])
    assert 0 < ref["probability"][0] < 1  # borderline: neither verdict is certain
    assert ds.chaos_verdict.values.ravel()[0] == 1
    np.testing.assert_allclose(ds.divergence_median.values.ravel(), ref["median"], rtol=0.05)
    # The thresholds are traced options: other values, other verdicts, same probabilities.
    strict = ss.EnsembleTest(n_twins=8, p_regular=0.0, p_chaotic=0.5)
    ds2 = ss.classify_grid(
        v0=np.array([v0]), T01=np.array([t01]), T02=t02, indicators=("twin", strict)
    )
    np.testing.assert_array_equal(ds2.chaos_probability, ds.chaos_probability)
    want = np.where(p <= 0.0, 0, np.where(p >= 0.5, 2, 1))
    np.testing.assert_array_equal(ds2.chaos_verdict.values.ravel(), want)


def test_single_mass():
    """A single mass on its Coulomb limit cycle (a periodic stick-slip orbit, exact D of
    the size of the perturbation): every twin regular."""
    single = _classify(models.SingleMassBelt(m=1.5, k=2.0), v0=np.array([0.3, 0.6]))
    assert (single.status == 0).all() and (single.ensemble_status == 0).all()
    assert single.chaos_probability.dims == ("v0", "oscillator")
    assert (single.chaos_probability == 0).all() and (single.chaos_verdict == 0).all()
    assert float(single.divergence_median.max()) < 0.05


def test_a_failed_ensemble_solve_is_marked_where_the_point_is_ok():
    """The ensemble's pairs need more steps than the nominal solve: with
    ``max_steps=3000`` the point's ``status`` is 0 and ``ensemble_status`` 1. Its
    floats are NaN and its verdict's 0 is no "regular": the variables' attributes must
    name ``ensemble_status`` (they named ``status`` alone, which is 0 here)."""
    one = models.SingleMassBelt(friction=models.Coulomb(static=1.0, kinetic=0.5))
    ds = ss.classify_grid(
        one,
        v0=np.array([0.3]),
        indicators=ss.EnsembleTest(n_twins=2),
        numerics=ss.Numerics(max_steps=3000),
    ).isel(v0=0)
    assert int(ds.status) == 0 and int(ds.ensemble_status) != 0
    for name in (*VARIABLES, "chaos_verdict"):
        attrs = ds[name].attrs
        assert attrs["ancillary_variables"].split() == ["status", "ensemble_status"], name
        assert "ensemble_status != 0" in attrs["comment"], name
    assert np.isnan(ds.chaos_probability.values).all()
    assert "select status == 0 and ensemble_status == 0" in ds.chaos_verdict.attrs["comment"]
    # The other indicators' own solves: their floats name their statuses too.
    for ind in (ss.LyapunovExponent(), ss.ZeroOneTest()):
        var = ind.resolve(t_transient=60.0, t_end=120.0, dtype="float64").variables()[0]
        assert var.attrs["ancillary_variables"] == f"status {var.name}_status", var.name


@pytest.mark.slow
def test_chain_against_the_exact_ensemble():
    """A chaotic and a periodic 3-block chain point: the probability of every block as
    the exact reference's ensemble (8 twins); chaotic 1, periodic 0."""
    chain = models.SpringBlockChain(3, friction=models.InverseVelocity(static=1.0, delta=1.0))
    ds = _classify(chain, v0=np.array([0.2, 1.2]))
    assert dict(ds.sizes) == {"v0": 2, "oscillator": 3}
    directions = ss.ensemble_directions(0, 8, 3)
    for v0 in (0.2, 1.2):
        ref = reference.reference_ensemble(models.with_parameters(chain, {"v0": v0}), directions)
        np.testing.assert_array_equal(ds.chaos_probability.sel(v0=v0), ref["probability"])
    np.testing.assert_array_equal(ds.chaos_probability.sel(v0=0.2), [1, 1, 1])
    np.testing.assert_array_equal(ds.chaos_probability.sel(v0=1.2), [0, 0, 0])


#: Weakly chaotic points of the sections, found with the ensemble on the baseline
#: points whose twin divergence is within 0.08 of alpha (probabilities 0.3 .. 0.7).
WEAK = [(1.1, 23.0, 19.62), (0.6, 5.0, 19.62), (1.3, 26.0, 19.62), (2.9, 29.43, 48.0)]


@pytest.mark.slow
def test_ensembles_agree_with_the_exact_reference(paper_points):
    """The paper's named points and the weak points, 32 twins: the probabilities agree
    within twice their binomial error (README, "The paper and the exact solution")."""
    n_twins = 32
    directions = ss.ensemble_directions(0, n_twins, 2)
    ensemble = ss.EnsembleTest(n_twins=n_twins)
    points = [*paper_points.items(), *((f"weak {k + 1}", p) for k, p in enumerate(WEAK))]
    rows = []
    for label, (v0, t01, t02) in points:
        ds = ss.classify_grid(
            v0=np.array([v0]), T01=np.array([t01]), T02=t02, indicators=("twin", ensemble)
        )
        ref = reference.reference_ensemble(models.TwoMassBelt(v0=v0, T01=t01, T02=t02), directions)
        p = ds.chaos_probability.values.ravel()
        pe = ref["probability"]
        sigma = np.sqrt((p * (1 - p) + pe * (1 - pe)) / n_twins)
        rows.append(
            (
                label,
                (v0, t01, t02),
                p,
                ds.chaos_probability_error.values.ravel(),
                pe,
                ref["error"],
                ds.divergence_median.values.ravel(),
                ref["median"],
                np.abs(p - pe) <= 2 * sigma + 1e-12,
            )
        )
    for row in rows:  # the README's table (run with -s)
        print(
            " | ".join(np.array2string(np.asarray(v, float), precision=3) for v in row[2:]), row[:2]
        )
    assert all(row[-1].all() for row in rows)
    exact = {row[0]: row[4] for row in rows}
    for label in ("fig9", "fig10", "fig11a"):  # periodic: every exact twin regular
        np.testing.assert_array_equal(exact[label], 0.0)
    np.testing.assert_array_equal(exact["fig8"], 1.0)
    # Figure 7 (lambda about 0.04-0.06 s-1): one exact twin of 32 is still below alpha
    # at the end of the window (measured 31/32 for both oscillators, as ours).
    assert (exact["fig7"] >= 0.9).all()
    for label in ("weak 1", "weak 2", "weak 3", "weak 4", "fig11b", "fig12"):
        assert ((exact[label] > 0) & (exact[label] < 1)).any(), label  # really uncertain


def test_probability_is_the_exact_fraction_of_twins():
    """A free mass (no spring, no friction) moving at ``u``: the divergence of twin ``k``
    is analytic, ``D_k = perturbation * max(|cos + t_1 sin|, |cos + T sin|)`` of its
    direction (``omega = 1`` s-1 without a spring; ``A = u (T - t_1) / 2``). With
    ``alpha`` between the third and fourth largest ``D_k`` exactly 3 of 10 twins
    diverge: ``chaos_probability`` must be 3 / 10 and, with ``p_regular = 0.3``, the
    verdict regular (``p <= p_regular``). The mean over the twins was computed as a sum
    times ``1 / 10``: 0.30000000000000004, uncertain."""
    t1, t_end, u, pert, n_twins = 20.0, 40.0, 0.5, 0.005, 10
    theta = ss.ensemble_directions(0, n_twins, 1)[:, 0]
    c, s = theta[:, 0], theta[:, 1]
    d = pert * np.maximum(np.abs(c + t1 * s), np.abs(c + t_end * s))
    top = np.sort(d)[::-1]
    assert top[2] - top[3] > 1e-3 * top[2]  # a clean gap: no rounding decides
    alpha = 0.5 * (top[2] + top[3])
    free = models.SingleMassBelt(k=0.0, friction=models.Coulomb(static=0.0, kinetic=0.0))
    ensemble = ss.EnsembleTest(n_twins=n_twins, p_regular=0.3, p_chaotic=0.9)
    ds = ss.classify_grid(
        free,
        v0=np.array([0.5]),
        indicators=ensemble,
        protocol=ss.Protocol(t_end=t_end, t_transient=t1, alpha=alpha, y0=(0.0, u)),
    ).isel(v0=0, oscillator=0)
    assert int(ds.status) == 0 and int(ds.ensemble_status) == 0
    np.testing.assert_allclose(float(ds.amplitude), 0.5 * u * (t_end - t1), rtol=1e-12)
    np.testing.assert_allclose(float(ds.divergence_median), np.median(d), rtol=1e-9)
    assert float(ds.chaos_probability) == 3 / 10
    np.testing.assert_allclose(float(ds.chaos_probability_error), math.sqrt(0.21 / 10), rtol=1e-15)
    assert int(ds.chaos_verdict) == 0  # regular: p = 0.3 <= p_regular
