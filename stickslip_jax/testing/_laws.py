"""Friction laws of the reference integrator (plain NumPy, independent of the library).

A law is a static limit ``F_s = static >= 0`` and a kinetic law ``T(w, s)``, written
with ``s`` standing for ``sign(w)`` of the relative velocity ``w = v0 - v`` (belt
velocity minus mass velocity); a positive ``T`` drives the mass along the belt.  The
reference only calls ``kinetic`` with ``s = +1`` or ``s = -1`` (the slip direction of
the current segment, also at ``w = 0`` itself: ``T(0+, +1)``, ``T(0-, -1)``), so the
one-sided limits at ``w = 0`` are exact.  ``static == 0`` makes a contact frictionless:
the reference then applies no friction force at all (mode ``FREE``).

Every ``kinetic`` accepts Python floats (the fast path of the vector field) as well as
NumPy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "CoulombLaw",
    "CubicLaw",
    "FrictionLaw",
    "Frictionless",
    "InverseVelocityLaw",
    "StribeckLaw",
]


class FrictionLaw:
    """Base class of the reference's friction laws.

    Subclasses define the attribute (or property) ``static`` (the static limit
    ``F_s >= 0``) and :meth:`kinetic`.
    """

    static: float

    def kinetic(self, w: Any, s: Any) -> Any:
        """Kinetic friction ``T(w, s)`` at relative velocity ``w`` with ``s = sign(w)``."""
        raise NotImplementedError


def _nonnegative(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"`{name}` must be finite and >= 0, got {value!r}")
    return value


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"`{name}` must be finite and > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class Frictionless(FrictionLaw):
    """No friction at all: ``F_s = 0``, ``T = 0`` (mode ``FREE``)."""

    @property
    def static(self) -> float:  # type: ignore[override]
        return 0.0

    def kinetic(self, w: Any, s: Any) -> Any:
        return 0.0 * w


@dataclass(frozen=True)
class CubicLaw(FrictionLaw):
    """The paper's law (Awrejcewicz, Dzyubak & Grebogi 2005)::

        T(w, s) = T0 s - a w + b w**3,   a = 3 T0 / (4 v*),   b = T0 / (4 v*^3)

    Static limit ``F_s = T0``; the kinetic force falls from ``T0`` at ``w = 0+`` to its
    minimum ``T0 / 2`` at ``|w| = v*``.

    Attributes:
        T0: Static friction force (>= 0).
        vstar: Relative velocity of minimum kinetic friction (> 0).
    """

    T0: float
    vstar: float
    a: float = field(init=False, repr=False, compare=False)
    b: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        T0 = _nonnegative("T0", self.T0)
        vstar = _positive("vstar", self.vstar)
        object.__setattr__(self, "T0", T0)
        object.__setattr__(self, "vstar", vstar)
        object.__setattr__(self, "a", 0.75 * T0 / vstar)  # a = 3 T0 / (4 v*)
        object.__setattr__(self, "b", 0.25 * T0 / vstar**3)  # b = T0 / (4 v*^3)

    @property
    def static(self) -> float:  # type: ignore[override]
        return self.T0

    def kinetic(self, w: Any, s: Any) -> Any:
        return self.T0 * s - self.a * w + self.b * w * w * w


@dataclass(frozen=True)
class CoulombLaw(FrictionLaw):
    """Coulomb friction: ``T(w, s) = F_k s`` while slipping, ``|T| <= F_s`` sticking.

    With ``static > kinetic`` the friction force jumps at break-away from the static
    value ``-F`` to ``T(0±, ±1) = ±F_k``.

    Attributes:
        static: Static friction force ``F_s``.
        kinetic_force: Kinetic friction force ``F_k <= F_s`` (constructor argument
            ``kinetic``; the name ``kinetic`` is the law's method).
    """

    static: float
    kinetic_force: float

    def __init__(self, static: float, kinetic: float) -> None:
        fs = _nonnegative("static", static)
        fk = _nonnegative("kinetic", kinetic)
        if fk > fs:
            raise ValueError(f"`kinetic` ({fk!r}) must not exceed `static` ({fs!r})")
        object.__setattr__(self, "static", fs)
        object.__setattr__(self, "kinetic_force", fk)

    def kinetic(self, w: Any, s: Any) -> Any:
        return self.kinetic_force * s + 0.0 * w


@dataclass(frozen=True)
class StribeckLaw(FrictionLaw):
    """Exponential Stribeck friction with an optional viscous term::

        T(w, s) = s (F_k + (F_s - F_k) exp(-(w / v_s)**2)) + c_v w

    Attributes:
        static: Static friction force ``F_s`` (also ``T(0+, 1)``).
        kinetic_force: High-speed level ``F_k`` (constructor argument ``kinetic``).
        v_s: Stribeck velocity (> 0).
        viscous: Viscous coefficient ``c_v >= 0``.
    """

    static: float
    kinetic_force: float
    v_s: float
    viscous: float

    def __init__(self, static: float, kinetic: float, v_s: float, viscous: float = 0.0) -> None:
        object.__setattr__(self, "static", _nonnegative("static", static))
        object.__setattr__(self, "kinetic_force", _nonnegative("kinetic", kinetic))
        object.__setattr__(self, "v_s", _positive("v_s", v_s))
        object.__setattr__(self, "viscous", _nonnegative("viscous", viscous))

    def kinetic(self, w: Any, s: Any) -> Any:
        r = w / self.v_s
        decay = np.exp(-(r * r))
        fk = self.kinetic_force
        return s * (fk + (self.static - fk) * decay) + self.viscous * w


@dataclass(frozen=True)
class InverseVelocityLaw(FrictionLaw):
    """Velocity-weakening law of Leine et al. (1998): ``T(w, s) = F_s s / (1 + delta |w|)``.

    Attributes:
        static: Static friction force ``F_s``.
        delta: Weakening coefficient ``delta >= 0`` [s/m].
    """

    static: float
    delta: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "static", _nonnegative("static", self.static))
        object.__setattr__(self, "delta", _nonnegative("delta", self.delta))

    def kinetic(self, w: Any, s: Any) -> Any:
        return self.static * s / (1.0 + self.delta * abs(w))
