"""Building reference systems: the paper's :class:`Params`, extra forces, and
:func:`exact_system`, the converter from the library's model objects.

The converter reads only parameter *values* and the structure (which class, which
law, which forces) of a library model and rebuilds ``K``, ``C``, the friction laws and
the forces with this package's own NumPy code, so a wrong equation in the library is
not copied into the reference.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._laws import CoulombLaw, CubicLaw, FrictionLaw, InverseVelocityLaw, StribeckLaw
from ._system import ExactSystem

__all__ = [
    "DEFAULT_Y0",
    "CubicSpringForce",
    "HarmonicForce",
    "Params",
    "exact_system",
    "resolve_system",
]

#: The paper's initial condition ``(x1, v1, x2, v2)``.
DEFAULT_Y0: tuple[float, float, float, float] = (0.01, 0.5, 0.01, 0.5)


def _weights(mass: int | None, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weights of shape ``(n,)`` (or ``(n, 1)`` for ``x`` of shape ``(n, k)``): 1 on the
    1-based ``mass``, on every mass for ``None``."""
    n = x.shape[0]
    if mass is None:
        out = np.ones(n)
    elif 1 <= mass <= n:
        out = np.zeros(n)
        out[mass - 1] = 1.0
    else:
        raise ValueError(f"`mass` must lie in 1 .. {n}, got {mass!r}")
    return out.reshape((n,) + (1,) * (x.ndim - 1))


@dataclass(frozen=True)
class HarmonicForce:
    """Extra force ``F cos(Omega t + phase)`` on mass ``mass`` (1-based) or on all (None)."""

    F: float
    Omega: float
    phase: float = 0.0
    mass: int | None = None

    def __call__(self, t: Any, x: NDArray[np.float64], v: NDArray[np.float64]) -> Any:
        drive = self.F * np.cos(self.Omega * np.asarray(t, dtype=float) + self.phase)
        return _weights(self.mass, x) * drive

    @property
    def period(self) -> float:
        """``2 pi / |Omega|`` (infinite for ``Omega = 0``)."""
        return 2 * np.pi / abs(self.Omega) if self.Omega else np.inf


@dataclass(frozen=True)
class CubicSpringForce:
    """Extra force ``-k3 x_i**3`` on mass ``mass`` (1-based) or on every mass (None)."""

    k3: float
    mass: int | None = None

    def __call__(self, t: Any, x: NDArray[np.float64], v: NDArray[np.float64]) -> Any:
        return -self.k3 * x**3 * _weights(self.mass, x)


@dataclass(frozen=True)
class Params:
    """The paper's two-oscillator belt system (Awrejcewicz, Dzyubak & Grebogi 2005)::

        m1 x1'' = -(k1 + k2) x1 + k2 x2 + T1(w1),   m2 x2'' = k2 (x1 - x2) + T2(w2)

    with cubic laws ``T_i = T0i s - a_i w + b_i w**3`` (:class:`CubicLaw`).  Accepted
    wherever an :class:`ExactSystem` is (through :meth:`exact_system`); its default
    initial state is :data:`DEFAULT_Y0`.

    Attributes:
        v0: Belt speed.
        T01, T02: Static friction forces of masses 1 and 2.
        m1, m2: Masses.
        k1: Wall spring (wall -- mass 1).  k2: Coupling spring (mass 1 -- mass 2).
        vstar1, vstar2: Characteristic velocities ``v*`` of the friction laws.
    """

    v0: float
    T01: float
    T02: float
    m1: float = 4.0
    m2: float = 3.0
    k1: float = 11.77
    k2: float = 7.85
    vstar1: float = 4.0
    vstar2: float = 3.0

    @property
    def n(self) -> int:
        """Number of masses (2)."""
        return 2

    @property
    def default_y0(self) -> tuple[float, ...]:
        """The paper's initial state :data:`DEFAULT_Y0`."""
        return DEFAULT_Y0

    @property
    def masses(self) -> tuple[float, float]:
        """``(m1, m2)``."""
        return (float(self.m1), float(self.m2))

    @property
    def t0(self) -> tuple[float, float]:
        """Static friction levels ``(T01, T02)``."""
        return (float(self.T01), float(self.T02))

    @property
    def alpha(self) -> tuple[float, float]:
        """Linear friction coefficients ``a_i = 3 T0i / (4 vstar_i)``."""
        return (0.75 * self.t0[0] / float(self.vstar1), 0.75 * self.t0[1] / float(self.vstar2))

    @property
    def beta(self) -> tuple[float, float]:
        """Cubic friction coefficients ``b_i = T0i / (4 vstar_i**3)``."""
        return (
            self.t0[0] / (4.0 * float(self.vstar1) ** 3),
            self.t0[1] / (4.0 * float(self.vstar2) ** 3),
        )

    @property
    def stiffness(self) -> NDArray[np.float64]:
        """``K = [[k1 + k2, -k2], [-k2, k2]]``."""
        k1, k2 = float(self.k1), float(self.k2)
        return np.array([[k1 + k2, -k2], [-k2, k2]])

    def exact_system(self) -> ExactSystem:
        """The same system as an :class:`ExactSystem`."""
        laws = (CubicLaw(self.T01, self.vstar1), CubicLaw(self.T02, self.vstar2))
        return ExactSystem(float(self.v0), np.array(self.masses), self.stiffness, None, laws)

    def spring_forces(self, y: ArrayLike) -> NDArray[np.float64]:
        """Spring forces ``(F1, F2)`` for ``y`` of shape ``(4,)`` or ``(k, 4)``."""
        arr = np.asarray(y, dtype=float)
        x1, x2 = arr[..., 0], arr[..., 2]
        f1 = -(self.k1 + self.k2) * x1 + self.k2 * x2
        f2 = self.k2 * (x1 - x2)
        return np.stack([f1, f2], axis=-1)

    def friction(self, i: int, w: ArrayLike, sign: ArrayLike) -> NDArray[np.float64]:
        """Kinetic friction ``T_i(w) = T0i sign - a_i w + b_i w**3`` with a given sign."""
        if i not in (0, 1):
            raise ValueError(f"mass index must be 0 (x1) or 1 (x2), got {i!r}")
        w_arr = np.asarray(w, dtype=float)
        sgn = np.asarray(sign, dtype=float)
        return self.t0[i] * sgn - self.alpha[i] * w_arr + self.beta[i] * w_arr**3


# -- the converter ----------------------------------------------------------------------


def _num(value: Any) -> float:
    return float(np.asarray(value, dtype=float))


def _per_mass(value: Any, n: int, name: str) -> NDArray[np.float64]:
    """A field given as one number, an array or a tuple of ``n`` numbers, as ``(n,)``."""
    if isinstance(value, tuple):
        if len(value) != n:
            raise ValueError(f"`{name}`: expected {n} values, got {len(value)}")
        return np.array([_num(v) for v in value])
    return np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()


def _laws(models: Any, value: Any, n: int) -> tuple[FrictionLaw, ...]:
    """The reference laws of ``n`` contacts from a library law or a tuple of ``n``."""
    if isinstance(value, tuple):
        if len(value) != n:
            raise ValueError(f"expected {n} friction laws, got {len(value)}")
        return tuple(_laws(models, law, 1)[0] for law in value)
    fields = {
        models.CubicFriction: (CubicLaw, ("T0", "vstar")),
        models.Coulomb: (CoulombLaw, ("static", "kinetic")),
        models.Stribeck: (StribeckLaw, ("static", "kinetic", "v_s", "viscous")),
        models.InverseVelocity: (InverseVelocityLaw, ("static", "delta")),
    }.get(type(value))
    if fields is None:
        raise TypeError(f"exact_system: no reference friction law for {type(value).__name__}")
    cls, names = fields
    columns = [_per_mass(getattr(value, name), n, name) for name in names]
    return tuple(cls(*(float(c[i]) for c in columns)) for i in range(n))


def _forces(models: Any, forces: Any) -> tuple[Any, ...]:
    out: list[Any] = []
    for force in forces:
        if type(force) is models.HarmonicForcing:
            out.append(
                HarmonicForce(_num(force.F), _num(force.Omega), _num(force.phase), force.mass)
            )
        elif type(force) is models.CubicSpring:
            out.append(CubicSpringForce(_num(force.k3), force.mass))
        else:
            raise TypeError(f"exact_system: no reference force for {type(force).__name__}")
    return tuple(out)


def _two_mass(models: Any, s: Any) -> ExactSystem:
    names = ("v0", "T01", "T02", "m1", "m2", "k1", "k2", "vstar1", "vstar2")
    return Params(*(_num(getattr(s, name)) for name in names)).exact_system()


def _single(models: Any, s: Any) -> ExactSystem:
    K = np.array([[_num(s.k)]])
    C = np.array([[_num(s.c)]])
    laws = _laws(models, s.friction_law, 1)
    return ExactSystem(_num(s.v0), np.array([_num(s.m)]), K, C, laws, _forces(models, s.forces))


def _chain(models: Any, s: Any) -> ExactSystem:
    n = int(s.blocks)
    K = np.diag(_per_mass(s.k_p, n, "k_p"))
    if n > 1:
        for j, kc in enumerate(_per_mass(s.k_c, n - 1, "k_c")):  # spring j: blocks j, j+1
            K[j, j] += kc
            K[j + 1, j + 1] += kc
            K[j, j + 1] -= kc
            K[j + 1, j] -= kc
    C = np.diag(_per_mass(s.c, n, "c"))
    masses = _per_mass(s.m, n, "m")
    laws = _laws(models, s.friction_law, n)
    return ExactSystem(_num(s.v0), masses, K, C, laws, _forces(models, s.forces))


def _belt(models: Any, s: Any) -> ExactSystem:
    K = np.array(np.asarray(s.stiffness, dtype=float))
    n = K.shape[0]
    C = np.array(np.asarray(s.damping, dtype=float))
    masses = _per_mass(s.m, n, "m")
    laws = _laws(models, s.friction_law, n)
    return ExactSystem(_num(s.v0), masses, K, C, laws, _forces(models, s.forces))


def exact_system(system: Any) -> tuple[ExactSystem, tuple[float, ...]]:
    """The reference system and default initial state of a library model.

    Supported (exact classes; a subclass may change the equations and is refused):
    ``TwoMassBelt`` (``K = [[k1 + k2, -k2], [-k2, k2]]``, cubic laws), ``SingleMassBelt``
    (``K = [[k]]``, ``C = [[c]]``), ``SpringBlockChain`` (``K = diag(k_p)`` plus the
    chain Laplacian of the couplings ``k_c``, ``C = diag(c)``) and ``BeltSystem`` (its
    ``stiffness`` and ``damping`` matrices); laws ``CubicFriction``, ``Coulomb``,
    ``Stribeck``, ``InverseVelocity``; forces ``HarmonicForcing`` and ``CubicSpring``.

    Returns:
        ``(ExactSystem, y0)`` with ``y0 = system.initial_state()``.

    Raises:
        TypeError: For any other system, law or force (the message names its class).
    """
    from stickslip_jax import models  # lazily: importing the reference needs no JAX

    builders = {
        models.TwoMassBelt: _two_mass,
        models.SingleMassBelt: _single,
        models.SpringBlockChain: _chain,
        models.BeltSystem: _belt,
    }
    builder = builders.get(type(system))
    if builder is None:
        raise TypeError(
            f"exact_system: cannot convert a {type(system).__name__}; supported are "
            "TwoMassBelt, SingleMassBelt, SpringBlockChain and BeltSystem"
        )
    converted = builder(models, system)
    y0 = tuple(float(v) for v in np.asarray(system.initial_state(), dtype=float).reshape(-1))
    return converted, y0


def resolve_system(system: Any) -> tuple[ExactSystem, tuple[float, ...] | None]:
    """``(ExactSystem, default initial state or None)`` for an :class:`ExactSystem`, a
    :class:`Params` (default :data:`DEFAULT_Y0`) or a library model (converted by
    :func:`exact_system`, default its ``initial_state()``)."""
    if isinstance(system, ExactSystem):
        return system, None
    if isinstance(system, Params):
        return system.exact_system(), system.default_y0
    return exact_system(system)
