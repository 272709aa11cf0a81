r"""The smooth (Filippov-regularised) vector field of any belt system, for gradients.

The classification integrates the smoothed system *plus a sticking projection*, which
switches discretely and cannot be differentiated. The differentiable path integrates a
smooth regularisation of the same model instead, built from the same system object (no
second copy of any equation): ``sign(w)`` in each friction law becomes
``s = tanh(w / eps)``,

.. math:: T_{\epsilon}(w) = T(w, \tanh(w/\epsilon)).

A stuck mass then creeps inside the layer ``|w| ~ eps`` while ``|F_i| < F_s,i = T(0+)``
and leaves it once ``|F_i|`` exceeds ``F_s,i``; as ``eps -> 0`` the solutions and their
sensitivities converge to those of the non-smooth system (see
``stickslip_jax.api._amplitudes``). That holds for laws whose static limit is the
kinetic law's value at ``w -> 0+`` (the paper's cubic law, Stribeck, inverse velocity:
:data:`~stickslip_jax.models.CONTINUOUS_LAWS`).

**A static limit above the kinetic law** (Coulomb friction with ``F_s > F_k``, or a law
this module does not know) adds a plateau of height ``F_s - T(0+)`` inside the layer,
switched off once the applied force exceeds the static limit:

.. math:: T_{\epsilon}(w) = T(w, s) + (F_s - T(0^+, 1))\, s\,
          \tfrac12\bigl(1 - \tanh\tfrac{|w| - \kappa\epsilon}{\epsilon}\bigr)\, z,
          \qquad \tau z' = \tfrac12\bigl(1 - \tanh\tfrac{|F| - F_s}{\gamma F_s}\bigr) - z,

with ``kappa = 10``, ``gamma = 1e-6`` and ``tau = 1e-6`` s. ``z`` (one per contact) is
part of the integrated state: the step-size control then resolves the drop of the
friction at break-away, and with it the jump of the sensitivities (a switch on the
force alone, outside the state, is stepped over and gives derivatives wrong by up to a
factor of three; with ``z``: 0.07 % on the Coulomb oscillator's analytic derivative).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..models import AbstractBeltSystem, has_static_excess
from ._field import interleave

__all__ = [
    "FORCE_WIDTH",
    "PLATEAU_WIDTH",
    "SWITCH_TIME",
    "smooth_field",
    "smooth_initial_state",
    "smooth_state_size",
]

#: ``kappa``: the half-width of the static plateau in units of ``eps``.
PLATEAU_WIDTH: float = 10.0
#: ``gamma``: the width of the plateau's switch-off in the applied force, relative to F_s.
FORCE_WIDTH: float = 1e-6
#: ``tau``: the time constant [s] of the plateau state ``z``.
SWITCH_TIME: float = 1e-6


def smooth_state_size(system: AbstractBeltSystem) -> int:
    """``2 n`` (positions and velocities), plus ``n`` plateau states where needed."""
    return 3 * system.n if has_static_excess(system) else 2 * system.n


def _held(system: AbstractBeltSystem, force, limit):
    """``1/2 (1 - tanh((|F| - F_s) / (gamma F_s)))``; 0 for a frictionless contact
    (``F_s = 0``: nothing holds it; a width of ``gamma * 0`` made this 0/0)."""
    holds = limit > 0
    width = FORCE_WIDTH * jnp.where(holds, limit, 1.0)  # no 0/0 in the value or gradient
    return jnp.where(holds, 0.5 * (1 - jnp.tanh((jnp.abs(force) - limit) / width)), 0.0)


def smooth_initial_state(system: AbstractBeltSystem, q0: Float[Array, " 2n"]) -> Array:
    """The smooth path's initial state: ``q0``, with the plateau states at rest."""
    if not has_static_excess(system):
        return q0
    force = system.applied_forces(0.0, q0[0::2], q0[1::2])
    return jnp.concatenate([q0, _held(system, force, system.static_limits())])


def smooth_field(t, y: Float[Array, " m"], args) -> Float[Array, " m"]:
    """``y' = f(t, y)`` of the regularised system; ``args = (system, eps)``; ``y`` is
    ``q`` (``2 n``) followed by the plateau states where needed."""
    system, eps = args
    n = system.n
    q = y[: 2 * n]
    x, v = q[0::2], q[1::2]
    force = system.applied_forces(t, x, v)
    w = system.belt_velocity() - v
    s = jnp.tanh(w / eps)
    friction = system.friction_forces(w, s)
    dz = None
    if has_static_excess(system):
        z = y[2 * n :]
        limit = system.static_limits()
        excess = limit - system.friction_forces(jnp.zeros((n,), w.dtype), jnp.ones((n,), w.dtype))
        plateau = 0.5 * (1 - jnp.tanh((jnp.abs(w) - PLATEAU_WIDTH * eps) / eps))
        friction = friction + excess * s * plateau * z
        dz = (_held(system, force, limit) - z) / SWITCH_TIME
    acc = (force + friction) / system.masses()
    dq = interleave(v, acc)
    return dq if dz is None else jnp.concatenate([dq, dz])
