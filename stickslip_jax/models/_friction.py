"""Friction laws: the paper's cubic law, Coulomb, exponential Stribeck, inverse velocity.

Each law is a static limit ``F_s`` and a kinetic law ``T(w, s)`` written with ``s`` for
``sign(w)`` (see :class:`~stickslip_jax.models.AbstractFriction`); ``w = v0 - x'`` is
the belt's velocity relative to the mass, and ``T > 0`` drives the mass along the belt.
"""

from __future__ import annotations

from typing import ClassVar

import jax.numpy as jnp

from ._base import AbstractFriction
from ._parameters import ParameterInfo

__all__ = [
    "CONTINUOUS_LAWS",
    "Coulomb",
    "CubicFriction",
    "InverseVelocity",
    "Stribeck",
    "has_static_excess",
]

_FORCE = {"units": "N", "lower": 0.0}


def _sign(w, s):
    return jnp.sign(w) if s is None else s


class CubicFriction(AbstractFriction):
    r"""The paper's law (Awrejcewicz, Dzyubak & Grebogi 2005, section 2, Figure 2).

    .. math:: T(w) = T_0 \operatorname{sign}(w) - a w + b w^3,\quad
              a = \frac{3 T_0}{4 v^*},\quad b = \frac{T_0}{4 {v^*}^3}

    ``T0`` [N] is the static limit and the value at ``w -> 0+``; the kinetic force falls
    to its minimum ``T0 / 2`` at ``|w| = v*`` [m/s] and rises again beyond.
    """

    continuous_at_breakaway: ClassVar[bool] = True
    parameter_info: ClassVar = {
        "T0": ParameterInfo("maximum static friction force", **_FORCE),
        "vstar": ParameterInfo(
            "relative velocity of minimum kinetic friction", "m s-1", lower=0.0, lower_open=True
        ),
    }
    T0: float = 30.0
    vstar: float = 4.0

    def static_limit(self):
        return jnp.asarray(self.T0)

    def __call__(self, w, s=None):
        T0, vstar = self.T0, self.vstar
        a = 0.75 * T0 / vstar
        b = 0.25 * T0 / vstar**3
        return T0 * _sign(w, s) - a * w + b * w**3


class Coulomb(AbstractFriction):
    r"""Coulomb friction with a static force at least the kinetic one (a jump at 0).

    .. math:: T(w) = F_k \operatorname{sign}(w), \quad |T(0)| \le F_s

    ``static`` ``F_s`` [N] holds a stuck mass; ``kinetic`` ``F_k <= F_s`` [N] acts
    while it slips.
    """

    parameter_info: ClassVar = {
        "static": ParameterInfo("static friction force", **_FORCE),
        "kinetic": ParameterInfo("kinetic friction force", **_FORCE, at_most="static"),
    }
    static: float = 1.0
    kinetic: float = 0.5

    def static_limit(self):
        return jnp.asarray(self.static)

    def __call__(self, w, s=None):
        return self.kinetic * _sign(w, s)


class Stribeck(AbstractFriction):
    r"""Exponential Stribeck friction with an optional viscous term.

    .. math:: T(w) = \operatorname{sign}(w)\,\bigl(F_k + (F_s - F_k)\,
              e^{-(|w|/v_s)^2}\bigr) + c_v\, w

    ``static`` ``F_s`` [N] (the static limit and the value at ``w -> 0+``), ``kinetic``
    ``F_k`` [N] (the level at high speed), ``v_s`` [m/s] the Stribeck velocity,
    ``viscous`` ``c_v`` [N s/m].
    """

    continuous_at_breakaway: ClassVar[bool] = True
    parameter_info: ClassVar = {
        "static": ParameterInfo("static friction force", **_FORCE),
        "kinetic": ParameterInfo("kinetic (high-speed) friction force", **_FORCE),
        "v_s": ParameterInfo("Stribeck velocity", "m s-1", lower=0.0, lower_open=True),
        "viscous": ParameterInfo("viscous friction coefficient", "N s m-1", lower=0.0),
    }
    static: float = 1.0
    kinetic: float = 0.5
    v_s: float = 0.1
    viscous: float = 0.0

    def static_limit(self):
        return jnp.asarray(self.static)

    def __call__(self, w, s=None):
        decay = jnp.exp(-((w / self.v_s) ** 2))
        return _sign(w, s) * (self.kinetic + (self.static - self.kinetic) * decay) + (
            self.viscous * w
        )


class InverseVelocity(AbstractFriction):
    r"""Velocity-weakening friction of Leine, van Campen, de Kraker and van den Steen,
    *Stick-slip vibrations induced by alternate friction models*, Nonlinear Dynamics
    16 (1998) 41-54:

    .. math:: T(w) = \frac{F_s \operatorname{sign}(w)}{1 + \delta |w|}

    ``static`` ``F_s`` [N], ``delta`` ``\delta`` [s/m].
    """

    continuous_at_breakaway: ClassVar[bool] = True
    parameter_info: ClassVar = {
        "static": ParameterInfo("static friction force", **_FORCE),
        "delta": ParameterInfo("velocity-weakening coefficient", "s m-1", lower=0.0),
    }
    static: float = 1.0
    delta: float = 3.0

    def static_limit(self):
        return jnp.asarray(self.static)

    def __call__(self, w, s=None):
        return self.static * _sign(w, s) / (1 + self.delta * jnp.abs(w))


#: The built-in laws whose static limit equals the kinetic law at ``w -> 0+`` for every
#: parameter value (``F_s = T(0+, 1)``; they set ``continuous_at_breakaway``).
CONTINUOUS_LAWS: tuple[type[AbstractFriction], ...] = (CubicFriction, Stribeck, InverseVelocity)


def has_static_excess(system) -> bool:
    """Whether a contact of ``system`` may have a static limit above its kinetic law at
    ``w -> 0+``: a law that does not declare ``continuous_at_breakaway = True`` (Coulomb,
    or a user's law by default); decided from the law classes, before tracing."""
    laws = system.friction()
    laws = laws if isinstance(laws, tuple) else (laws,)
    return not all(type(law).continuous_at_breakaway for law in laws)
