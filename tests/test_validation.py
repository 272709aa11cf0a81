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
#: The README's accuracy at the defaults (regular named points: amplitudes within
#: 0.015 %, longest stick times within 0.0003 s of the exact solution; measured at most
#: 1.46e-4 and 2.54e-4 s), with a modest margin.
AMPLITUDE_RTOL = 2e-4
STICK_ATOL = 4e-4


@pytest.fixture(scope="module")
def exact():
    return {
        name: reference.reference_indicators(reference.Params(*point))
        for name, (point, _) in PAPER.items()
    }


def _ours(point, **kwargs):
    v0, t01, t02 = point
    ds = ss.classify_grid(v0=np.array([v0]), T01=np.array([t01]), T02=np.array([t02]), **kwargs)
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
    np.testing.assert_allclose(ds.amplitude.values, ref["A"], rtol=AMPLITUDE_RTOL)
    np.testing.assert_allclose(ds.max_stick_time.values, ref["max_stick_time"], atol=STICK_ATOL)
    np.testing.assert_array_equal(ds.stick_class.values, ref["stick_class"])
    np.testing.assert_array_equal(ds.stick_count.values, ref["stick_count"])
    np.testing.assert_array_equal(ds.brief_stick.values, ref["brief_stick"].astype(int))
    np.testing.assert_allclose(ds.stick_fraction.values, ref["stick_fraction"], atol=1e-4)
    np.testing.assert_array_equal(ds.chaotic.values, ref["chaotic"].astype(int))
    # D is a small difference of two trajectories (measured within 1.2 %).
    np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=0.03)


@pytest.mark.parametrize("name", list(PAPER))
def test_chaos_flags_match_exact_at_default_settings(name, exact, ours):
    np.testing.assert_array_equal(ours[name].chaotic.values, exact[name]["chaotic"].astype(int))


@pytest.mark.parametrize("name", list(PAPER))
def test_tight_settings_track_the_exact_solution(name, exact, ours_tight):
    """Even on chaotic points the regularised solver converges to the exact trajectory:
    at ``rtol = atol = 1e-11``, band 1e-8 the amplitudes within 1e-4 (measured at most
    2.3e-5, at the chaotic Fig. 13), the longest stick times within 5e-4 s (2.4e-4 s),
    the divergence within 1 % (0.4 %); at the regular points within 1e-7 and 1e-7 s
    (measured 4e-9 and 9e-9 s)."""
    ref, ds = exact[name], ours_tight[name]
    regular = name in REGULAR
    np.testing.assert_allclose(ds.amplitude.values, ref["A"], rtol=1e-7 if regular else 1e-4)
    np.testing.assert_allclose(
        ds.max_stick_time.values, ref["max_stick_time"], atol=1e-7 if regular else 5e-4
    )
    np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=1e-3 if regular else 0.01)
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
    # The README's table: about linear in the band (measured at Fig. 9: amplitudes
    # 2.8e-4, 5.6e-5, 1.0e-6; longest stick times 3.7e-3, 3.7e-4, 4.2e-6 s).
    assert 1e-4 < amp[0] < 1e-3 and 1e-3 < stick[0] < 1e-2  # a visible error at 1e-2
    assert amp[1] < amp[0] / 3 and stick[1] < stick[0] / 5
    assert amp[2] < 3e-6 and stick[2] < 1e-5


def test_convergence_as_the_tolerance_shrinks(exact):
    point, _ = PAPER["fig10"]
    errs = [_errors(point, exact["fig10"], rtol=tol, atol=tol) for tol in (1e-5, 1e-7, 1e-9)]
    # Measured at Fig. 10: amplitudes 1.8e-3, 2.0e-4, 2.4e-6; stick times 9.4e-3, 1.7e-3,
    # 3.5e-7 s (README's tolerance table).
    assert errs[0][0] < 5e-3 and errs[1][0] < 5e-4 and errs[2][0] < 1e-5
    assert errs[0][1] < 2e-2 and errs[1][1] < 4e-3 and errs[2][1] < 2e-6
    assert errs[2][0] < errs[1][0] / 20 < errs[0][0] / 20
