"""Validation against the independent exact event-driven solution (stickslip_jax.testing).

Reference values are computed here, at test time, by the exact mode-switching
integrator, which shares no code with the library.
"""

import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import testing as reference

# The paper's named points (Figures 7-13) and what the paper says about them.
PAPER = {
    "fig7": ((1.0, 30.0, 19.62), {"chaotic": (1, 1), "stick_class": (3, 4)}),
    "fig8": ((0.9, 29.43, 15.0), {"chaotic": (1, 1), "stick_class": (3, 4)}),
    "fig9": ((2.5, 30.0, 19.62), {"chaotic": (0, 0), "stick_class": (2, 1)}),
    "fig10": ((1.5, 0.5, 19.62), {"chaotic": (0, 0), "stick_class": (0, 3)}),
    "fig11a": ((1.4, 29.43, 40.0), {"chaotic": (0, 0)}),
    "fig11b": ((1.4, 29.43, 34.0), {"chaotic": (1, 1)}),
    # "oscillator 2 in slip-slip chaotic motion"
    "fig12": ((3.4, 41.0, 19.62), {"chaotic": (None, 1), "stick_class": (None, 0)}),
    "fig13": ((3.3, 29.43, 36.0), {"chaotic": (None, 1), "stick_class": (None, 0)}),
}
REGULAR = ("fig9", "fig10", "fig11a")
TIGHT = {"rtol": 1e-11, "atol": 1e-11, "regularisation": 1e-8}


@pytest.fixture(scope="module")
def exact():
    return {
        name: reference.reference_indicators(reference.Params(*point))
        for name, (point, _) in PAPER.items()
    }


def _ours(point, **kwargs):
    v0, t01, t02 = point
    ds = ss.classify_grid(
        v0=np.array([v0]), T01=np.array([t01]), T02=np.array([t02]), chunk_size=1, **kwargs
    )
    return ds.squeeze(("v0", "T01", "T02"))


@pytest.fixture(scope="module")
def ours():
    return {name: _ours(point) for name, (point, _) in PAPER.items()}


@pytest.fixture(scope="module")
def ours_tight():
    return {name: _ours(point, **TIGHT) for name, (point, _) in PAPER.items()}


@pytest.mark.parametrize("name", REGULAR)
def test_regular_points_match_exact(name, exact, ours):
    ref, ds = exact[name], ours[name]
    assert (ds.status == 0).all()
    np.testing.assert_allclose(ds.amplitude.values, ref["A"], rtol=1e-3)
    np.testing.assert_allclose(ds.max_stick_time.values, ref["max_stick_time"], atol=0.02)
    np.testing.assert_array_equal(ds.stick_class.values, ref["stick_class"])
    np.testing.assert_array_equal(ds.stick_count.values, ref["stick_count"])
    np.testing.assert_array_equal(ds.brief_stick.values, ref["brief_stick"].astype(int))
    np.testing.assert_allclose(ds.stick_fraction.values, ref["stick_fraction"], atol=1e-3)
    np.testing.assert_array_equal(ds.chaotic.values, ref["chaotic"].astype(int))
    np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=0.1)


@pytest.mark.parametrize("name", list(PAPER))
def test_chaos_flags_match_exact_at_default_settings(name, exact, ours):
    np.testing.assert_array_equal(ours[name].chaotic.values, exact[name]["chaotic"].astype(int))


@pytest.mark.parametrize("name", list(PAPER))
def test_tight_settings_track_the_exact_solution(name, exact, ours_tight):
    """Even on chaotic points the regularised solver converges to the exact trajectory."""
    ref, ds = exact[name], ours_tight[name]
    np.testing.assert_allclose(ds.amplitude.values, ref["A"], rtol=1e-3)
    np.testing.assert_allclose(ds.max_stick_time.values, ref["max_stick_time"], atol=0.02)
    np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=0.02)
    np.testing.assert_array_equal(ds.stick_class.values, ref["stick_class"])
    np.testing.assert_array_equal(ds.chaotic.values, ref["chaotic"].astype(int))


def test_paper_claims_that_the_exact_solution_confirms(exact, ours_tight):
    """Each statement of the paper that the exact solution confirms, we reproduce.

    Statements the exact solution contradicts are reported in the README, not tested.
    """
    confirmed = 0
    for name, (_, claims) in PAPER.items():
        for key, values in claims.items():
            ref_key = {"chaotic": "chaotic", "stick_class": "stick_class"}[key]
            for i, value in enumerate(values):
                if value is None:
                    continue
                if int(exact[name][ref_key][i]) != value:
                    continue  # the paper and the exact solution disagree
                confirmed += 1
                assert int(ours_tight[name][key].values[i]) == value, (name, key, i)
    assert confirmed >= 20


def _errors(point, ref, **kwargs):
    ds = _ours(point, **kwargs)
    amp = float(np.max(np.abs(ds.amplitude.values / ref["A"] - 1)))
    stick = float(np.max(np.abs(ds.max_stick_time.values - ref["max_stick_time"])))
    return amp, stick


def test_convergence_as_the_band_shrinks(exact):
    point, _ = PAPER["fig9"]
    errs = [
        _errors(point, exact["fig9"], regularisation=band, rtol=1e-10, atol=1e-10)
        for band in (1e-2, 1e-3, 1e-5)
    ]
    amp = [e[0] for e in errs]
    stick = [e[1] for e in errs]
    assert amp[0] > amp[1] > amp[2]
    assert stick[0] > stick[1] > stick[2]
    assert amp[2] < amp[0] / 30 and stick[2] < stick[0] / 30


def test_convergence_as_the_tolerance_shrinks(exact):
    point, _ = PAPER["fig10"]
    errs = [_errors(point, exact["fig10"], rtol=tol, atol=tol) for tol in (1e-5, 1e-7, 1e-9)]
    assert errs[2][0] < errs[0][0] / 10
    assert errs[2][1] < errs[0][1]
