"""The model: two masses on a moving belt with dry friction (paper eq. (1)).

Awrejcewicz, Dzyubak & Grebogi, *Estimation of chaotic and regular (stick-slip and
slip-slip) oscillations exhibited by coupled oscillators with dry friction*, Nonlinear
Dynamics 42 (2005), section 2::

    m1 x1'' = -(k1 + k2) x1 + k2 x2 + T1(w1)
    m2 x2'' =  k2 x1 - k2 x2        + T2(w2)

    w_i = v0 - x_i'                      (relative velocity, belt minus mass)
    T_i(w) = T0i sign(w) - a_i w + b_i w^3
    a_i = 3 T0i / (4 v*_i),   b_i = T0i / (4 v*_i^3)

Units are SI throughout (m, s, kg, N); the paper gives none. ``sign(0)`` is set-valued:
with ``w_i = 0`` the mass sticks (``x_i' = v0``) while the spring force on it obeys
``|F_i| <= T0i``, and slips again in the direction of ``F_i`` once ``|F_i| > T0i``.

This module holds the parameters, the friction law and the *regularised* vector field
that the batch solver integrates (a smoothed friction law plus a projection onto the
sticking state, see :class:`Regularisation` and ``_solve.py``).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

__all__ = [
    "DEFAULT_PARAMETERS",
    "DEFAULT_Y0",
    "PARAMETER_NAMES",
    "Params",
    "Regularisation",
]

#: Names of the model parameters, in the order used throughout the package.
PARAMETER_NAMES: tuple[str, ...] = (
    "v0",
    "T01",
    "T02",
    "m1",
    "m2",
    "k1",
    "k2",
    "vstar1",
    "vstar2",
)

#: The paper's fixed values (section 5). ``v0``, ``T01`` and ``T02`` are swept there;
#: the defaults below are the paper's regular point of Figure 9.
DEFAULT_PARAMETERS: dict[str, float] = {
    "v0": 2.5,
    "T01": 30.0,
    "T02": 19.62,
    "m1": 4.0,
    "m2": 3.0,
    "k1": 11.77,
    "k2": 7.85,
    "vstar1": 4.0,
    "vstar2": 3.0,
}

#: The paper's initial state ``(x1, x1', x2, x2')``.
DEFAULT_Y0: tuple[float, float, float, float] = (0.01, 0.5, 0.01, 0.5)

#: CF metadata of each parameter: (long_name, units).
PARAMETER_ATTRS: dict[str, tuple[str, str]] = {
    "v0": ("belt velocity", "m s-1"),
    "T01": ("maximum static friction force on mass 1", "N"),
    "T02": ("maximum static friction force on mass 2", "N"),
    "m1": ("mass 1", "kg"),
    "m2": ("mass 2", "kg"),
    "k1": ("stiffness of the wall spring", "N m-1"),
    "k2": ("stiffness of the coupling spring", "N m-1"),
    "vstar1": ("relative velocity of maximum friction, mass 1", "m s-1"),
    "vstar2": ("relative velocity of maximum friction, mass 2", "m s-1"),
}

#: Parameters that must be strictly positive (the others must be non-negative).
POSITIVE_PARAMETERS: frozenset[str] = frozenset({"m1", "m2", "k1", "k2", "vstar1", "vstar2"})


class Params(eqx.Module):
    """Model parameters of equation (1); every field is a scalar or an array.

    Under ``jax.vmap`` each field carries a leading batch axis; the vector field is
    written for one parameter set.

    **Fields** (SI units):

    - ``v0``: belt velocity [m/s].
    - ``T01``, ``T02``: maximum static friction forces ``T0i`` [N]; ``0`` means a
      frictionless mass that never sticks.
    - ``m1``, ``m2``: masses [kg] (paper: 4, 3).
    - ``k1``, ``k2``: wall and coupling spring stiffness [N/m] (paper: 11.77, 7.85).
    - ``vstar1``, ``vstar2``: relative velocities ``v*_i`` of maximum friction [m/s]
      (paper: 4, 3).
    """

    v0: Float[ArrayLike, ...]
    T01: Float[ArrayLike, ...]
    T02: Float[ArrayLike, ...]
    m1: Float[ArrayLike, ...] = DEFAULT_PARAMETERS["m1"]
    m2: Float[ArrayLike, ...] = DEFAULT_PARAMETERS["m2"]
    k1: Float[ArrayLike, ...] = DEFAULT_PARAMETERS["k1"]
    k2: Float[ArrayLike, ...] = DEFAULT_PARAMETERS["k2"]
    vstar1: Float[ArrayLike, ...] = DEFAULT_PARAMETERS["vstar1"]
    vstar2: Float[ArrayLike, ...] = DEFAULT_PARAMETERS["vstar2"]

    @property
    def T0(self) -> Float[Array, 2]:
        """``(T01, T02)`` [N]."""
        return jnp.stack([jnp.asarray(self.T01), jnp.asarray(self.T02)])

    @property
    def mass(self) -> Float[Array, 2]:
        """``(m1, m2)`` [kg]."""
        return jnp.stack([jnp.asarray(self.m1), jnp.asarray(self.m2)])

    @property
    def vstar(self) -> Float[Array, 2]:
        """``(v*1, v*2)`` [m/s]."""
        return jnp.stack([jnp.asarray(self.vstar1), jnp.asarray(self.vstar2)])


def spring_forces(params: Params, x: Float[Array, 2]) -> Float[Array, 2]:
    """Spring forces ``F_1 = -(k1 + k2) x1 + k2 x2`` and ``F_2 = k2 (x1 - x2)`` [N]."""
    k1, k2 = params.k1, params.k2
    f1 = -(k1 + k2) * x[0] + k2 * x[1]
    f2 = k2 * (x[0] - x[1])
    return jnp.stack([f1, f2])


def kinetic_friction(
    params: Params, w: Float[Array, 2], band: Float[ArrayLike, ""]
) -> Float[Array, 2]:
    """Smoothed kinetic friction ``T0i sat(w/band) - a_i w + b_i w^3`` [N].

    ``sat(s) = clip(s, -1, 1)`` replaces ``sign`` inside the band ``|w| < band``: the
    law is exact outside the band and Lipschitz (slope ``T0i / band``) inside it.
    """
    T0, vstar = params.T0, params.vstar
    a = 0.75 * T0 / vstar
    b = 0.25 * T0 / vstar**3
    return T0 * jnp.clip(w / band, -1.0, 1.0) - a * w + b * w**3


def static_friction(params: Params, force: Float[Array, 2]) -> Float[Array, 2]:
    """Friction on a stuck mass: it balances the spring force up to ``T0i`` [N].

    ``clip(-F_i, -T0i, T0i)``; the resulting acceleration
    ``(F_i + clip(-F_i, -T0i, T0i)) / m_i`` is zero while ``|F_i| <= T0i`` and is the
    exact break-away acceleration ``(F_i - T0i sign F_i) / m_i`` after it, continuous in
    ``F_i``.
    """
    T0 = params.T0
    return jnp.clip(-force, -T0, T0)


def vector_field(
    params: Params,
    q: Float[Array, 4],
    stuck: Float[Array, 2],
    band: Float[ArrayLike, ""],
) -> Float[Array, 4]:
    """Time derivative of ``q = (x1, x1', x2, x2')`` given the stick flags.

    ``stuck[i] = 1`` selects the static friction law of :func:`static_friction`,
    ``0`` the smoothed kinetic law of :func:`kinetic_friction`.
    """
    x = jnp.stack([q[0], q[2]])
    v = jnp.stack([q[1], q[3]])
    force = spring_forces(params, x)
    w = params.v0 - v
    friction = jnp.where(
        stuck > 0.5, static_friction(params, force), kinetic_friction(params, w, band)
    )
    acc = (force + friction) / params.mass
    return jnp.stack([v[0], acc[0], v[1], acc[1]])


class Regularisation(eqx.Module):
    """Regularisation of the non-smooth friction law: smoothing band plus projection.

    The batch solver integrates a *regularised* system and converges to the exact
    non-smooth (Filippov) solution as ``band -> 0`` (see the README's convergence
    study):

    - **Smoothing.** ``sign(w)`` in the kinetic law is replaced by
      ``clip(w / band, -1, 1)``: exact for ``|w| >= band``, Lipschitz inside, so a mass
      that passes through ``w = 0`` (``|F_i| > T0i``) crosses a continuous vector field.
    - **Sticking projection.** After every accepted step, a slipping mass with
      ``|w_i| <= band`` (or whose ``w_i`` changed sign during the step) and
      ``|F_i| <= T0i`` is projected onto the sticking state: ``x_i' := v0`` and its stick
      flag is set. A stuck mass obeys the static law (zero acceleration while
      ``|F_i| <= T0i``, the exact break-away acceleration after); it is re-projected
      while ``|F_i| <= T0i`` and released once ``|w_i| > band``.

    **Fields:**

    - ``band``: half-width of the smoothing band in relative velocity [m/s]; default
      ``1e-5``. Errors scale roughly linearly with it; smaller costs more steps near
      stick-slip transitions.
    """

    band: float = 1e-5

    def __check_init__(self):
        if not (isinstance(self.band, int | float) and math.isfinite(self.band)):
            raise ValueError(f"`band` must be a finite float, got {self.band!r}.")
        if not 0 < self.band < 1:
            raise ValueError(f"`band` must lie in (0, 1) [m/s], got {self.band!r}.")
