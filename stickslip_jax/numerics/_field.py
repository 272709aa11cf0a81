"""The regularised vector field and the sticking projection, for any belt system.

The state of ``C`` copies of a system of ``n`` masses integrated together is a dict
``{"q": (C, 2n), "stuck": (C, n)}``: ``q = (x_1, x_1', ..., x_n, x_n')`` and ``stuck``
holds the stick flags as 0./1. floats (their time derivative is zero; they change only
in the projection). Everything here uses only the methods of
:class:`~stickslip_jax.models.AbstractBeltSystem`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Bool, Float

from ..models import AbstractBeltSystem, has_static_excess

__all__ = [
    "Args",
    "can_hold",
    "forces_of",
    "hidden_breakaway",
    "hidden_stick",
    "interleave",
    "positions",
    "project",
    "project_initial",
    "vector_field",
    "velocities",
]


class Args(eqx.Module):
    """Everything the vector field, projection and monitors need (all traced).

    - ``system``: one system, its parameters scalars.
    - ``band``: the smoothing band [m/s] (see ``Regularisation``).
    - ``t_window``, ``t_end``: the analysis window [s].
    - ``escape_radius``: the solve stops once ``|q|`` exceeds it.
    """

    system: AbstractBeltSystem
    band: Float[ArrayLike, ""]
    t_window: Float[ArrayLike, ""]
    t_end: Float[ArrayLike, ""]
    escape_radius: Float[ArrayLike, ""]


def positions(q: Float[Array, "C 2n"]) -> Float[Array, "C n"]:
    return q[:, 0::2]


def velocities(q: Float[Array, "C 2n"]) -> Float[Array, "C n"]:
    return q[:, 1::2]


def interleave(x: Float[Array, " n"], v: Float[Array, " n"]) -> Float[Array, " 2n"]:
    """``(x_1, v_1, ..., x_n, v_n)``.

    A stack of the ``2 n`` scalars: ``stack([x, v], -1).reshape(-1)`` computes the same
    but made the vmapped twin solve 1.45x slower on the CPU (measured: the layout of the
    stacked pair costs a transpose per stage).
    """
    return jnp.stack([c for i in range(x.shape[0]) for c in (x[i], v[i])])


def point_field(
    system: AbstractBeltSystem,
    t: Float[ArrayLike, ""],
    q: Float[Array, " 2n"],
    stuck: Float[Array, " n"],
    band: Float[ArrayLike, ""],
) -> Float[Array, " 2n"]:
    """Time derivative of one copy's ``q`` given its stick flags.

    ``stuck[i] = 1`` selects the static law: ``-F_i`` while ``|F_i| <= F_s,i`` (the mass
    moves with the belt), the kinetic law at break-away ``T_i(0, -sign F_i)`` after
    (for the paper's law ``(F_i - T0i sign F_i) / m_i``, continuous in ``F_i``); ``0``
    the kinetic law ``T_i(w_i, clip(w_i / band, -1, 1))``.
    """
    x, v = q[0::2], q[1::2]
    force = system.applied_forces(t, x, v)
    w = system.belt_velocity() - v
    # ``w * (1 / band)``, not ``w / band``: the form XLA compiles a division by a
    # constant band to, so results stay bit for bit those of the published runs.
    kinetic = system.friction_forces(w, jnp.clip(w * (1 / band), -1.0, 1.0))
    limit = system.static_limits()
    # A stuck mass: static friction balances the force while it can; beyond the limit
    # the mass breaks away against the kinetic law at w = 0+ in the slip direction
    # (``-sign F``). For a law with T(0+) = F_s (the paper's) this is
    # ``clip(-F, -F_s, F_s)``, continuous in F; for a static limit above the kinetic
    # force (Coulomb) the friction drops at break-away, as it should.
    if has_static_excess(system):
        breakaway = system.friction_forces(jnp.zeros_like(w), -jnp.sign(force))
        static = jnp.where(jnp.abs(force) <= limit, -force, breakaway)
    else:  # the same, cheaper (decided at trace time from the law classes)
        static = jnp.clip(-force, -limit, limit)
    acc = (force + jnp.where(stuck > 0.5, static, kinetic)) / system.masses()
    return interleave(v, acc)


def vector_field(t, y: dict, args: Args) -> dict:
    """The regularised field of ``C`` copies (a diffrax ``ODETerm`` vector field)."""
    dq = jax.vmap(point_field, in_axes=(None, None, 0, 0, None))(
        args.system, t, y["q"], y["stuck"], args.band
    )
    return {"q": dq, "stuck": jnp.zeros_like(y["stuck"])}


def forces_of(system: AbstractBeltSystem, t, q: Float[Array, "C 2n"]) -> Float[Array, "C n"]:
    """The applied forces ``F_i`` of each copy [N]."""
    return jax.vmap(system.applied_forces, in_axes=(None, 0, 0))(t, positions(q), velocities(q))


def can_hold(system: AbstractBeltSystem, force: Float[Array, "C n"]) -> Bool[Array, "C n"]:
    """Whether static friction can hold each mass against ``force``."""
    limit = system.static_limits()[None, :]
    return (jnp.abs(force) <= limit) & (limit > 0)


def project(args: Args, t1, y0: dict, y1: dict) -> dict:
    """The sticking projection applied to the end of a step ``y0 -> y1`` at ``t1``.

    A slipping mass whose relative velocity is inside the band (or changed sign during
    the step) and whose applied force the static friction can hold becomes stuck, with
    ``x_i' := v0``. A stuck mass stays stuck until it leaves the band, and is
    re-projected onto ``x_i' = v0`` while ``|F_i| <= F_s,i``.
    """
    system = args.system
    v0 = system.belt_velocity()
    w0 = v0 - velocities(y0["q"])
    v1 = velocities(y1["q"])
    w1 = v0 - v1
    hold = can_hold(system, forces_of(system, t1, y1["q"]))
    in_band = jnp.abs(w1) <= args.band
    crossed = w0 * w1 < 0
    was_stuck = y0["stuck"] > 0.5
    new_stick = ~was_stuck & (in_band | crossed) & hold
    stay_stuck = was_stuck & in_band
    stuck = new_stick | stay_stuck
    snap = new_stick | (stay_stuck & hold)
    # ``q.at[:, 1::2].set(where(snap, v0, v1))`` as a select over the whole state: the
    # same values, without a scatter kernel per step (a lane-step 3-4 % cheaper,
    # benchmarks/RESULTS.md, section W).
    copies, size = y1["q"].shape
    snap_q = jnp.stack([jnp.zeros_like(snap), snap], axis=-1).reshape(copies, size)
    q = jnp.where(snap_q, v0, y1["q"])
    return {"q": q, "stuck": stuck.astype(y1["stuck"].dtype)}


#: Interior times ``t0 + k h / 8`` (k = 1 .. 7) at which :func:`hidden_breakaway` looks.
#: Three (``h / 4``) missed the excursion of ``tests/test_solve.py``'s forced mass in
#: ``classify_grid``'s steps (amplitude 0.82 against 0.43); seven cost a forced single
#: mass 1.34x its time (0.50 -> 0.67 s, 256 points), and nothing where no force depends
#: on time itself.
_INTERIOR = tuple(k / 8 for k in range(1, 8))


def hidden_breakaway(args: Args, t0, t1, y0: dict, y1: dict) -> Bool[Array, ""]:
    """Whether a step hides a break-away: a mass stuck and held at both ends of the step
    whose applied force exceeds its static limit inside it, at an interior time
    ``t0 + k h / 8`` (the state interpolated linearly; a held mass moves on a straight
    line) or at the peak of a parabola through three neighbouring samples (a peak
    between two samples).

    A held mass's motion has no error to control, so the steps grow long while every
    mass is stuck; a force that depends on time itself (a forcing) can pass the limit
    and come back between the stages of one step, and the mass would stay stuck through
    it (a forced Coulomb mass broke away 4 s late, its positions then 1 m off). The
    solver rejects such a step; the shorter one lands its stages in the excursion. With
    the steps at most an eighth of the forcing's period (``_controller.max_step``) a
    sample falls every 1/64 of a period, and the parabola finds the peak of an
    excursion shorter than that (one of 1/140 at ``Omega = 30``, benchmarks/RESULTS.md
    section AM).
    """
    system = args.system
    limit = system.static_limits()[None, :]
    times = (t0, *(t0 + theta * (t1 - t0) for theta in _INTERIOR), t1)
    states = (
        y0["q"],
        *(y0["q"] + theta * (y1["q"] - y0["q"]) for theta in _INTERIOR),
        y1["q"],
    )
    # |F| - F_s at the ends and the interior times, shape (9, C, n): > 0 cannot hold.
    excess = jnp.stack(
        [jnp.abs(forces_of(system, t, q)) - limit for t, q in zip(times, states, strict=True)]
    )
    held = (y0["stuck"] > 0.5) & (y1["stuck"] > 0.5) & (excess[0] <= 0) & (excess[-1] <= 0)
    held = held & (limit > 0)
    # The parabola through each three neighbouring samples, where it bends down and its
    # peak lies between the outer two.
    left, centre, right = excess[:-2], excess[1:-1], excess[2:]
    curvature = left - 2 * centre + right
    bent = curvature < 0
    safe = jnp.where(bent, curvature, -1)
    between = bent & (jnp.abs(left - right) <= 2 * jnp.abs(safe))
    peak = jnp.where(between, centre - (right - left) ** 2 / (8 * safe), centre)
    return jnp.any(held & jnp.any((centre > 0) | (peak > 0), axis=0))


def hidden_stick(args: Args, y0: dict, y1: dict, slope0, slope1) -> Bool[Array, ""]:
    """Whether a step hides a stick: a mass slipping at both ends of the step, its
    relative velocity ``w`` of one sign at both, whose velocity reaches the belt's and
    comes back inside the step.

    ``slope0``, ``slope1``: ``h dq/dt`` at the step's ends (shape of ``y0["q"]``). ``w``
    inside the step is the cubic Hermite interpolant of its end values and slopes; the
    step hides a stick where an extremum of the interpolant strictly inside the step
    has the other sign, or lies inside the band, with both ends outside the band.

    The projection sees a crossing of ``w = 0`` only at a step's ends. A mass that
    reaches the belt speed tangentially (its slip acceleration near zero there, with a
    force between the kinetic and the static friction) overshoots it for a moment and
    comes back, and one step can span both crossings: it slipped on where the exact
    solution sticks (a forced Coulomb mass: positions 2.6e-3 m off for 2.6 s). The
    solver rejects such a step, and the shorter one ends past the first crossing
    (where it can stick or, beyond its static limit, slip the other way). For a law
    continuous at break-away such a touch has ``|F| = F_s`` with the force moving out
    of the limit (a graze, no stick), so the solver checks laws with a static excess
    only (``models.has_static_excess``). The extremum from the end slopes costs a
    Coulomb mass's grid about 1.08x (sampling the dense output at 7 times cost 2x;
    benchmarks/RESULTS.md, section AM).
    """
    v0 = args.system.belt_velocity()
    w0 = v0 - velocities(y0["q"])
    w1 = v0 - velocities(y1["q"])
    m0, m1 = -velocities(slope0), -velocities(slope1)
    # w(s) = (2s^3 - 3s^2 + 1) w0 + (s^3 - 2s^2 + s) m0 + (3s^2 - 2s^3) w1 + (s^3 - s^2) m1
    # on s in [0, 1]; w'(s) = a s^2 + b s + m0.
    a = 6 * (w0 - w1) + 3 * (m0 + m1)
    b = -6 * (w0 - w1) - 4 * m0 - 2 * m1
    disc = b * b - 4 * a * m0
    root = jnp.sqrt(jnp.maximum(disc, 0))
    linear = a == 0
    # Both ends outside the band: a mass that slips from inside it (it cannot hold) is
    # leaving the belt speed, not reaching it.
    outside = (jnp.abs(w0) > args.band) & (jnp.abs(w1) > args.band)
    slipping = (y0["stuck"] < 0.5) & (y1["stuck"] < 0.5) & (w0 * w1 > 0) & outside
    slipping = slipping & (disc >= 0)
    hidden = jnp.zeros_like(slipping)
    for sign in (1, -1):
        s = jnp.where(
            linear,
            -m0 / jnp.where(b == 0, 1, b),
            (-b + sign * root) / (2 * jnp.where(linear, 1, a)),
        )
        inside = (s > 0) & (s < 1)
        s2, s3 = s * s, s * s * s
        w = (
            (2 * s3 - 3 * s2 + 1) * w0
            + (s3 - 2 * s2 + s) * m0
            + (3 * s2 - 2 * s3) * w1
            + (s3 - s2) * m1
        )
        touched = (w * w0 <= 0) | (jnp.abs(w) <= args.band)
        hidden = hidden | (slipping & inside & touched)
    return jnp.any(hidden)


def project_initial(args: Args, t0, y0: dict) -> dict:
    """Project an initial state: masses at belt speed whose force is held stick."""
    return project(args, t0, y0, y0)
