"""The model pieces against analytic results."""

import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import stickslip_jax as ss
from stickslip_jax._model import Params, kinetic_friction, spring_forces, static_friction
from stickslip_jax._solve import hermite_extrema


def _params(**kw):
    base = {"v0": 2.5, "T01": 30.0, "T02": 19.62} | kw
    return Params(**{k: jnp.asarray(v) for k, v in base.items()})


def test_friction_law_outside_band():
    p = _params()
    w = jnp.array([0.7, -1.3])
    T0 = np.array([30.0, 19.62])
    vstar = np.array([4.0, 3.0])
    expected = T0 * np.sign(w) - 0.75 * T0 / vstar * w + 0.25 * T0 / vstar**3 * w**3
    np.testing.assert_allclose(kinetic_friction(p, w, 1e-5), expected, rtol=1e-14)
    # v*_i is the stationary point of T_i(w) for w > 0 (dT/dw = 0), value T0i / 2.
    grad = (
        kinetic_friction(p, jnp.array([4.0 + 1e-6, 3.0 + 1e-6]), 1e-5)
        - kinetic_friction(p, jnp.array([4.0 - 1e-6, 3.0 - 1e-6]), 1e-5)
    ) / 2e-6
    np.testing.assert_allclose(grad, 0.0, atol=1e-6)
    np.testing.assert_allclose(kinetic_friction(p, jnp.array([4.0, 3.0]), 1e-5), T0 / 2)


def test_static_friction_balances_up_to_T0():
    p = _params()
    force = jnp.array([10.0, -25.0])
    np.testing.assert_allclose(static_friction(p, force), [-10.0, 19.62])


def test_spring_forces():
    p = _params()
    np.testing.assert_allclose(
        spring_forces(p, jnp.array([1.0, 2.0])), [-(11.77 + 7.85) + 2 * 7.85, 7.85 * (1 - 2)]
    )


def test_frictionless_system_matches_modal_solution():
    # T01 = T02 = 0: a linear undamped system, solved exactly by the matrix exponential.
    m1, m2, k1, k2 = 4.0, 3.0, 11.77, 7.85
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    a[1, 0], a[1, 2] = -(k1 + k2) / m1, k2 / m1
    a[3, 0], a[3, 2] = k2 / m2, -k2 / m2
    y0 = np.array([0.01, 0.5, 0.01, 0.5])
    traj = ss.simulate(v0=1.0, T01=0.0, T02=0.0, t_end=30.0, dt_save=0.5)
    exact = np.stack([scipy.linalg.expm(a * t) @ y0 for t in traj.time.values])
    np.testing.assert_allclose(traj.position.values.T, exact[:, 0::2], atol=2e-7)
    np.testing.assert_allclose(traj.velocity.values.T, exact[:, 1::2], atol=2e-7)
    assert (traj.stuck == 0).all()


def test_frictionless_amplitudes_match_modal_solution():
    m1, m2, k1, k2 = 4.0, 3.0, 11.77, 7.85
    a = np.zeros((4, 4))
    a[0, 1] = a[2, 3] = 1.0
    a[1, 0], a[1, 2] = -(k1 + k2) / m1, k2 / m1
    a[3, 0], a[3, 2] = k2 / m2, -k2 / m2
    y0 = np.array([0.01, 0.5, 0.01, 0.5])
    ts = np.linspace(60.0, 120.0, 600_001)
    # exp(A t) y0 on a fine grid via the eigen-decomposition.
    lam, vec = np.linalg.eig(a)
    coef = np.linalg.solve(vec, y0)
    ys = np.real((vec[None, :, :] * (coef * np.exp(np.outer(ts, lam)))[:, None, :]).sum(-1))
    amp = 0.5 * (ys[:, 0::2].max(0) - ys[:, 0::2].min(0))
    ds = ss.classify_grid(v0=1.0, T01=0.0, T02=np.array([0.0]), chunk_size=4)
    np.testing.assert_allclose(ds.amplitude.values.ravel(), amp, rtol=1e-6)
    assert (ds.stick_count == 0).all()
    assert (ds.stick_class == 0).all()
    # A linear system is regular: the twin stays within 0.5% (+ tolerance) of A_i.
    assert (ds.divergence < 0.01).all()
    assert (ds.chaotic == 0).all()


@pytest.mark.parametrize("seed", range(5))
def test_hermite_extrema_of_a_cubic(seed):
    rng = np.random.default_rng(seed)
    c = rng.normal(size=4)
    h = rng.uniform(0.1, 2.0)

    def p(t):
        return c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3

    def dp(t):
        return c[1] + 2 * c[2] * t + 3 * c[3] * t**2

    lo, hi = hermite_extrema(
        jnp.asarray(p(0.0)), jnp.asarray(p(h)), jnp.asarray(dp(0.0)), jnp.asarray(dp(h)), h
    )
    dense = p(np.linspace(0, h, 200_001))
    np.testing.assert_allclose(float(lo), dense.min(), atol=1e-9)
    np.testing.assert_allclose(float(hi), dense.max(), atol=1e-9)


def test_stuck_masses_move_with_the_belt():
    traj = ss.simulate(v0=1.0, T01=30.0, T02=19.62, t_end=40.0, dt_save=0.01)
    x = traj.position.values
    v = traj.velocity.values
    force = np.stack([-(11.77 + 7.85) * x[0] + 7.85 * x[1], 7.85 * (x[0] - x[1])])
    T0 = np.broadcast_to(np.array([30.0, 19.62])[:, None], force.shape)
    stuck = traj.stuck.values == 1
    assert stuck[0].any() and stuck[1].any()
    # Stuck samples: at belt speed (the projection), force held. Exactly so, except for
    # samples inside the step of a break-away, where the dense interpolant sees the kink
    # of the acceleration: there within the stick band (1e-5 m/s).
    np.testing.assert_allclose(v[stuck], 1.0, atol=1e-5)
    assert np.mean(np.abs(v[stuck] - 1.0) < 1e-12) > 0.99
    assert (np.abs(force[stuck]) <= T0[stuck]).all()
    # Samples at belt speed with a force clearly inside the friction cone are stuck.
    clearly = (np.abs(v - 1.0) < 1e-12) & (np.abs(force) < T0 - 0.5)
    assert clearly.any()
    assert stuck[clearly].all()
