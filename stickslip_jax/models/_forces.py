"""Extra smooth forces: harmonic forcing and a cubic (nonlinear) spring."""

from __future__ import annotations

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ._base import AbstractForce
from ._parameters import ParameterInfo

__all__ = ["CubicSpring", "HarmonicForcing"]


def _selector(mass: int | None, n: int, dtype):
    """``(n,)`` weights: 1 on mass ``mass`` (1-based), or on every mass for ``None``."""
    if mass is None:
        return jnp.ones((n,), dtype)
    if not 1 <= mass <= n:
        raise ValueError(f"`mass` must lie in 1 .. {n}, got {mass!r}.")
    return jnp.zeros((n,), dtype).at[mass - 1].set(1)


def _check_mass(mass) -> None:
    if mass is not None and not (
        isinstance(mass, int) and not isinstance(mass, bool) and mass >= 1
    ):
        raise ValueError(f"`mass` must be a mass number 1, 2, ... or None, got {mass!r}.")


class HarmonicForcing(AbstractForce):
    r"""A harmonic force :math:`F \cos(\Omega t + \varphi)` on one mass or on every mass.

    ``F`` [N], ``Omega`` [rad/s], ``phase`` :math:`\varphi` [rad]; ``mass`` (static):
    the mass number (1-based), or ``None`` for every mass. A forced system is not
    autonomous: the phase-aware orbit indicator's time shifts are not symmetries then.
    """

    parameter_info: ClassVar = {
        "F": ParameterInfo("forcing amplitude", "N"),
        "Omega": ParameterInfo("forcing angular frequency", "rad s-1"),
        "phase": ParameterInfo("forcing phase", "rad"),
    }
    F: float = 1.0
    Omega: float = 1.0
    phase: float = 0.0
    mass: int | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        _check_mass(self.mass)

    def __call__(self, t, x, v):
        weights = _selector(self.mass, x.shape[0], x.dtype)
        return self.F * jnp.cos(self.Omega * t + self.phase) * weights

    def time_scale(self):
        """The period ``2 pi / |Omega|`` [s] (infinite for ``Omega = 0``)."""
        return 2 * jnp.pi / jnp.abs(jnp.asarray(self.Omega))


class CubicSpring(AbstractForce):
    r"""A cubic spring to the wall, :math:`-k_3 x_i^3`, on one mass or on every mass.

    ``k3`` [N/m^3] (negative: softening); ``mass`` as for :class:`HarmonicForcing`.
    """

    parameter_info: ClassVar = {"k3": ParameterInfo("cubic stiffness", "N m-3")}
    explicit_time: ClassVar[bool] = False
    k3: float = 1.0
    mass: int | None = eqx.field(default=None, static=True)

    def __check_init__(self):
        _check_mass(self.mass)

    def __call__(self, t, x, v):
        return -self.k3 * x**3 * _selector(self.mass, x.shape[0], x.dtype)
