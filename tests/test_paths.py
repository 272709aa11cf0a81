"""Paths the other tests do not take: trajectories against the exact solution, every
status flag, the automatic chunk size, and the protocol options' effect on the results,
each against the exact event-driven reference."""

from typing import ClassVar

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import stickslip_jax as ss
from stickslip_jax import models, testing as reference
from stickslip_jax.numerics import status_of
from stickslip_jax.sweep import BYTES_PER_POINT

FIG9 = (2.5, 30.0, 19.62)
FIG10 = (1.5, 0.5, 19.62)
FIG12 = (3.4, 41.0, 19.62)


@pytest.mark.parametrize("point", [FIG9, FIG10])
def test_simulate_tracks_the_exact_trajectory(point):
    """Positions and velocities of ``simulate`` at regular points, with stick-slip:
    within 2e-5 over the first 10 s, within 1e-3 over 120 s (the phase error of the
    default tolerances accumulates; measured 4e-6 and 4.1e-4 m)."""
    traj = ss.simulate(v0=point[0], T01=point[1], T02=point[2], dt_save=0.05)
    exact = reference.solve_exact(reference.Params(*point)).sample(traj.time.values)
    x, v = traj.position.values.T, traj.velocity.values.T
    early = traj.time.values <= 10.0
    np.testing.assert_allclose(x[early], exact[early][:, 0::2], atol=2e-5)
    np.testing.assert_allclose(x, exact[:, 0::2], atol=1e-3)
    np.testing.assert_allclose(v, exact[:, 1::2], atol=2e-3)
    # The stuck samples are where the exact solution sticks (away from transitions).
    stuck = traj.stuck.values.T == 1
    assert stuck.any()
    np.testing.assert_allclose(exact[:, 1::2][stuck], point[0], atol=1e-6)


class _Poison(models.AbstractForce):
    """A user's force that becomes NaN after ``t_bad``."""

    parameter_info: ClassVar = {"t_bad": models.ParameterInfo("time of the failure", "s")}
    t_bad: float = 5.0

    def __call__(self, t, x, v):
        return jnp.where(t > self.t_bad, jnp.nan, 0.0) * jnp.ones_like(x)

    def time_scale(self):
        return None  # a switch at t_bad, not a pulse


def test_every_status_flag():
    assert ss.STATUS_MEANINGS == ("ok", "max_steps_reached", "nonfinite", "escaped", "solver_error")
    # nonfinite: the model's forces become NaN (the point fails, its neighbour not).
    system = models.SingleMassBelt(forces=_Poison())
    ds = ss.classify_grid(
        system, v0=0.5, t_bad=np.array([5.0, 500.0]), t_end=20.0, t_transient=10.0
    )
    np.testing.assert_array_equal(ds.status.values, [2, 0])
    assert np.isnan(ds.amplitude.values[0]).all() and np.isfinite(ds.amplitude.values[1]).all()
    # max_steps_reached and escaped (also in test_batch.py), on one grid: the
    # frictionless point needs few steps, the other stick-slip steps.
    grid = {"v0": 2.5, "T01": 0.0, "T02": np.array([0.0, 19.62]), "t_end": 20.0}
    grid["t_transient"] = 10.0
    np.testing.assert_array_equal(ss.classify_grid(**grid, max_steps=300).status, [0, 1])
    np.testing.assert_array_equal(ss.classify_grid(**grid, escape_radius=1.5).status, [0, 3])
    # solver_error: any other diffrax failure code.
    q = jnp.zeros(4)
    for result in (diffrax.RESULTS.singular, diffrax.RESULTS.dt_min_reached):
        assert int(status_of(result, q)) == 4
    assert int(status_of(diffrax.RESULTS.successful, q.at[0].set(jnp.inf))) == 2


def test_simulate_marks_the_samples_after_a_failure_as_nan():
    """A point whose forces become NaN at 5 s: its samples before are those of the
    healthy point beside it, after it NaN (diffrax's fill value is inf), not stuck."""
    system = models.SingleMassBelt(forces=_Poison())
    traj = ss.simulate(system, v0=0.5, t_bad=np.array([5.0, 500.0]), t_end=10.0, dt_save=0.5)
    np.testing.assert_array_equal(traj.status.values, [2, 0])
    before, after = traj.time.values < 5.0, traj.time.values > 5.5
    for name in ("position", "velocity"):
        bad, good = traj[name].values[0, 0], traj[name].values[1, 0]
        assert np.isfinite(good).all(), name
        np.testing.assert_array_equal(bad[before], good[before], err_msg=name)
        assert np.isnan(bad[after]).all(), (name, bad[after])
    assert (traj.stuck.values[0, 0][after] == 0).all()


def test_memory_budget_sets_the_chunk_size():
    kw = {"v0": np.linspace(1.0, 3.0, 7), "T01": 30.0, "T02": 19.62, "t_end": 20.0}
    # (That the chunk size changes no result is test_batch.py's.)
    ds = ss.classify_grid(**kw, t_transient=10.0, memory_budget=3 * BYTES_PER_POINT)
    assert ds.attrs["chunk_size"] == 3 and (ds.status == 0).all()
    # A chain of 4 blocks needs twice the memory per point of the paper's 2 masses.
    chain = ss.classify_grid(
        models.SpringBlockChain(4),
        v0=np.linspace(0.5, 1.0, 8),  # 8 points: a share per device >= 4
        t_end=2.0,
        t_transient=1.0,
        memory_budget=6 * BYTES_PER_POINT,
    )
    assert chain.attrs["chunk_size"] == 3


def test_protocol_options_change_the_results_as_the_exact_solution_does():
    """``y0``, ``perturbation``, ``twin_components``, ``alpha`` and ``delta`` at the
    paper's points, each against the exact reference with the same option."""
    cases = [
        (FIG9, {"y0": (0.2, 0.0, -0.1, 1.0)}),
        (FIG9, {"perturbation": 0.02}),
        (FIG9, {"twin_components": ("v1",)}),
        (FIG12, {"alpha": 0.3}),
        (FIG9, {"delta": 0.5}),
    ]
    for point, option in cases:
        ds = ss.classify_grid(v0=point[0], T01=point[1], T02=point[2], **option)
        ref = reference.reference_indicators(reference.Params(*point), **option)
        regular = ~ref["chaotic"]  # a chaotic oscillator's amplitude is not converged
        np.testing.assert_allclose(
            ds.amplitude.values[regular], ref["A"][regular], rtol=2e-4, err_msg=str(option)
        )
        np.testing.assert_allclose(ds.divergence.values, ref["D"], rtol=0.05, err_msg=str(option))
        np.testing.assert_array_equal(ds.chaotic.values, ref["chaotic"], err_msg=str(option))
        np.testing.assert_array_equal(
            ds.brief_stick.values, ref["brief_stick"], err_msg=str(option)
        )
    # The options do change the results: alpha = 0.3 makes Fig. 12's first oscillator
    # chaotic (D = 0.32), delta = 0.5 drops condition (5) at Fig. 9, a larger twin offset
    # gives a proportionally larger divergence at a regular point.
    base12 = ss.classify_grid(v0=FIG12[0], T01=FIG12[1], T02=FIG12[2])
    alpha = ss.classify_grid(v0=FIG12[0], T01=FIG12[1], T02=FIG12[2], alpha=0.3)
    np.testing.assert_array_equal(base12.chaotic.values, [0, 1])
    np.testing.assert_array_equal(alpha.chaotic.values, [1, 1])
    base9 = ss.classify_grid(v0=FIG9[0], T01=FIG9[1], T02=FIG9[2])
    delta = ss.classify_grid(v0=FIG9[0], T01=FIG9[1], T02=FIG9[2], delta=0.5)
    assert base9.brief_stick.values.any() and not delta.brief_stick.values.all()
    big = ss.classify_grid(v0=FIG9[0], T01=FIG9[1], T02=FIG9[2], perturbation=0.02)
    np.testing.assert_allclose(big.divergence.values, 4 * base9.divergence.values, rtol=0.1)


@pytest.mark.parametrize(
    ("t_end", "dt_save", "samples"), [(0.3, 0.1, 4), (0.9, 0.3, 4), (0.7, 0.05, 15)]
)
def test_simulate_time_grid_ends_at_t_end(t_end, dt_save, samples):
    """``dt_save`` dividing ``t_end`` up to rounding: ``3 * 0.1 > 0.3`` put the last
    sample past ``t_end`` (the solve raised "saveat.ts must lie between t0 and t1"),
    ``3 * 0.3 < 0.9`` added a second sample an ulp before ``t_end``. The grid is
    ``0, dt_save, ..., t_end``, the trajectory the exact one."""
    system = models.SingleMassBelt(m=1.5, k=2.0, friction=models.Coulomb(static=1.0, kinetic=0.4))
    traj = ss.simulate(system, t_end=t_end, dt_save=dt_save)
    ts = traj.time.values
    assert ts.size == samples and ts[-1] == t_end
    np.testing.assert_allclose(ts, dt_save * np.arange(samples), rtol=0, atol=1e-12)
    exact = reference.solve_exact(system, None, t_end).sample(ts)
    np.testing.assert_allclose(traj.position.values[0], exact[:, 0], atol=1e-7)
    np.testing.assert_allclose(traj.velocity.values[0], exact[:, 1], atol=1e-7)
