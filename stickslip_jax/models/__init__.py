"""Models: friction laws, extra forces and belt-driven systems.

A system is an ``equinox.Module`` describing ``n`` masses on a belt moving at ``v0``,
each with one friction contact (see :class:`AbstractBeltSystem`); every analysis of
``stickslip_jax`` takes one as its first argument and defaults to the paper's
:class:`TwoMassBelt`. Write your own friction law by subclassing
:class:`AbstractFriction`, your own system by subclassing :class:`AbstractBeltSystem`.
"""

from ._base import (
    AbstractBeltSystem as AbstractBeltSystem,
    AbstractForce as AbstractForce,
    AbstractFriction as AbstractFriction,
)
from ._forces import CubicSpring as CubicSpring, HarmonicForcing as HarmonicForcing
from ._friction import (
    CONTINUOUS_LAWS as CONTINUOUS_LAWS,
    Coulomb as Coulomb,
    CubicFriction as CubicFriction,
    InverseVelocity as InverseVelocity,
    Stribeck as Stribeck,
    has_static_excess as has_static_excess,
)
from ._parameters import (
    Parameter as Parameter,
    ParameterInfo as ParameterInfo,
    parameter_values as parameter_values,
    with_parameters as with_parameters,
)
from ._systems import (
    BeltSystem as BeltSystem,
    SingleMassBelt as SingleMassBelt,
    SpringBlockChain as SpringBlockChain,
    TwoMassBelt as TwoMassBelt,
)
from ._time_scale import TimeScaleWarning as TimeScaleWarning
