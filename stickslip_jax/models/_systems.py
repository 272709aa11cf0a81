"""Built-in systems: the paper's two masses, a single mass, a spring-block chain and a
general linear system given by its matrices.

Every system here is ``n`` masses on a belt moving at ``v0`` (see
:class:`~stickslip_jax.models.AbstractBeltSystem`)::

    m_i x_i'' = F_i(t, x, x') + T_i(v0 - x_i'),   F = -K x - C x' + f(t, x, x')

with a stiffness matrix ``K``, a damping matrix ``C``, optional extra smooth forces ``f``
and one friction law ``T_i`` per mass.
"""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._base import AbstractBeltSystem, AbstractForce, AbstractFriction, per_mass
from ._friction import Coulomb, CubicFriction, InverseVelocity
from ._parameters import ParameterInfo
from ._system_arguments import (
    constructor_repr,
    extra_forces,
    forces_depend_on_time,
    forces_tuple,
    friction_argument,
    scalar_or_tuple,
    shortest_time_scale,
)

__all__ = ["BeltSystem", "SingleMassBelt", "SpringBlockChain", "TwoMassBelt"]

_V0 = ParameterInfo("belt velocity", "m s-1")
_MASS = ParameterInfo("mass", "kg", lower=0.0, lower_open=True)
_STIFF = {"units": "N m-1", "lower": 0.0}
_DAMP = {"units": "N s m-1", "lower": 0.0}
#: Default laws (Modules are immutable, so one instance serves every default).
_COULOMB = Coulomb()
_INVERSE = InverseVelocity()


class TwoMassBelt(AbstractBeltSystem):
    r"""The paper's system: two masses on a belt, eq. (1) of Awrejcewicz, Dzyubak and
    Grebogi, Nonlinear Dynamics 42 (2005)::

        m1 x1'' = -(k1 + k2) x1 + k2 x2 + T1(w1)
        m2 x2'' =  k2 x1 - k2 x2        + T2(w2),     w_i = v0 - x_i'

    with the paper's friction law (:class:`~stickslip_jax.models.CubicFriction`)
    ``T_i(w) = T0i sign(w) - a_i w + b_i w^3``, ``a_i = 3 T0i / (4 v*_i)``,
    ``b_i = T0i / (4 v*_i^3)``. Mass 1 hangs on the wall spring ``k1``; ``k2`` couples
    the masses (``k2 = 0``: two independent oscillators, mass 2 without a spring).

    **Parameters** (the paper's section 5; ``v0, T01, T02`` default to Figure 9's
    regular point): ``v0 = 2.5`` m/s, ``T01 = 30``, ``T02 = 19.62`` N, ``m1 = 4``,
    ``m2 = 3`` kg, ``k1 = 11.77``, ``k2 = 7.85`` N/m, ``vstar1 = 4``, ``vstar2 = 3`` m/s.
    ``T0i = 0`` is a frictionless mass.

    **Initial state** (the paper's): ``(x1, x1', x2, x2') = (0.01, 0.5, 0.01, 0.5)``.
    """

    parameter_info: ClassVar = {
        "v0": _V0,
        "T01": ParameterInfo("maximum static friction force on mass 1", "N", lower=0.0),
        "T02": ParameterInfo("maximum static friction force on mass 2", "N", lower=0.0),
        "m1": ParameterInfo("mass 1", "kg", lower=0.0, lower_open=True),
        "m2": ParameterInfo("mass 2", "kg", lower=0.0, lower_open=True),
        "k1": ParameterInfo("stiffness of the wall spring", **_STIFF),
        "k2": ParameterInfo("stiffness of the coupling spring", **_STIFF),
        "vstar1": ParameterInfo(
            "relative velocity of minimum kinetic friction, mass 1",
            "m s-1",
            lower=0.0,
            lower_open=True,
        ),
        "vstar2": ParameterInfo(
            "relative velocity of minimum kinetic friction, mass 2",
            "m s-1",
            lower=0.0,
            lower_open=True,
        ),
    }
    v0: float = 2.5
    T01: float = 30.0
    T02: float = 19.62
    m1: float = 4.0
    m2: float = 3.0
    k1: float = 11.77
    k2: float = 7.85
    vstar1: float = 4.0
    vstar2: float = 3.0

    @property
    def n(self) -> int:
        return 2

    def belt_velocity(self):
        return jnp.asarray(self.v0)

    def masses(self):
        return jnp.stack([jnp.asarray(self.m1), jnp.asarray(self.m2)])

    def applied_forces(self, t, x, v):
        k1, k2 = self.k1, self.k2
        f1 = -(k1 + k2) * x[0] + k2 * x[1]
        f2 = k2 * (x[0] - x[1])
        return jnp.stack([f1, f2])

    def explicit_time_dependence(self) -> bool:
        return False

    def friction(self):
        return CubicFriction(
            T0=jnp.stack([jnp.asarray(self.T01), jnp.asarray(self.T02)]),
            vstar=jnp.stack([jnp.asarray(self.vstar1), jnp.asarray(self.vstar2)]),
        )

    def initial_state(self):
        return (0.01, 0.5, 0.01, 0.5)


class AbstractLawsAndForcesSystem(AbstractBeltSystem):
    """What the single mass, the chain and the matrix system share: a belt at ``v0``, the
    friction law(s) ``friction_law`` and the extra forces ``forces`` (fields of the
    final classes), whose time dependence and time scale are the system's."""

    v0: eqx.AbstractVar[float]
    friction_law: eqx.AbstractVar[AbstractFriction | tuple[AbstractFriction, ...]]
    forces: eqx.AbstractVar[tuple[AbstractForce, ...]]

    def belt_velocity(self):
        return jnp.asarray(self.v0)

    def friction(self):
        return self.friction_law

    def explicit_time_dependence(self) -> bool:
        return forces_depend_on_time(self.forces)

    def time_scale(self):
        return shortest_time_scale(self.forces)


class SingleMassBelt(AbstractLawsAndForcesSystem):
    r"""One mass on a belt: the classic friction oscillator.

    .. math:: m x'' = -k x - c x' + f(t, x, x') + T(v_0 - x')

    **Parameters:** ``v0 = 0.5`` m/s, ``m = 1`` kg, ``k = 1`` N/m (``0``: no spring),
    ``c = 0`` N s/m, and those of ``friction`` (default
    ``Coulomb(static=1, kinetic=0.5)``: ``static``, ``kinetic``) and of ``forces``
    (e.g. :class:`~stickslip_jax.models.HarmonicForcing`: ``F``, ``Omega``, ``phase``).

    **Initial state:** ``(x, x') = (0, 0)``, at rest while the belt moves.
    """

    parameter_info: ClassVar = {
        "v0": _V0,
        "m": _MASS,
        "k": ParameterInfo("stiffness of the spring", **_STIFF),
        "c": ParameterInfo("damping coefficient", **_DAMP),
    }
    v0: float = 0.5
    m: float = 1.0
    k: float = 1.0
    c: float = 0.0
    friction_law: AbstractFriction = Coulomb()
    forces: tuple[AbstractForce, ...] = ()

    def __init__(
        self,
        *,
        v0: float = 0.5,
        m: float = 1.0,
        k: float = 1.0,
        c: float = 0.0,
        friction: AbstractFriction = _COULOMB,
        forces=(),
    ):
        self.v0, self.m, self.k, self.c = v0, m, k, c
        self.friction_law = friction_argument(friction, 1)
        if isinstance(self.friction_law, tuple):
            (self.friction_law,) = self.friction_law
        self.forces = forces_tuple(forces, 1)

    def __repr__(self):
        v = ("v0", self.v0, 0.5), ("m", self.m, 1.0), ("k", self.k, 1.0), ("c", self.c, 0.0)
        laws = ("friction", self.friction_law, _COULOMB), ("forces", self.forces, ())
        return constructor_repr(self, (), v + laws)

    @property
    def n(self) -> int:
        return 1

    def masses(self):
        return jnp.reshape(jnp.asarray(self.m), (1,))

    def applied_forces(self, t, x, v):
        return -self.k * x - self.c * v + extra_forces(self.forces, t, x, v)

    def initial_state(self):
        return (0.0, 0.0)


class SpringBlockChain(AbstractLawsAndForcesSystem):
    r"""A Burridge-Knopoff chain of ``n`` blocks on a belt.

    Blocks ``j = 1..n`` ride on the belt; each is held by a leaf spring ``k_p`` to a
    fixed frame and coupled to its neighbours by springs ``k_c`` (free ends):

    .. math:: m_j x_j'' = k_{c,j} (x_{j+1} - x_j) - k_{c,j-1} (x_j - x_{j-1}) - k_{p,j} x_j
              - c_j x_j' + f_j + T_j(v_0 - x_j')

    This is the model of R. Burridge and L. Knopoff, *Model and theoretical seismicity*,
    Bull. Seismol. Soc. Am. 57 (1967) 341-371, in the formulation of J. M. Carlson and
    J. S. Langer, *Mechanical model of an earthquake fault*, Phys. Rev. A 40 (1989)
    6470-6484, written in the frame where the driving plate is at rest and the
    surface (here the belt) moves at ``v0``: their ``U_j`` is ``-x_j`` and their
    friction ``F(U_j')`` is ``T_j(v0 - x_j')``. The friction is velocity weakening by
    default (:class:`~stickslip_jax.models.InverseVelocity`, Carlson and Langer's
    ``1 / (1 + 2 alpha v)`` shape).

    **Arguments:** ``n`` (static, the number of blocks, at least 1), and, each one
    number for every block or a tuple (``m``, ``k_p``, ``c``: ``n`` values; ``k_c``:
    ``n - 1`` values, one per coupling): ``m = 1`` kg, ``k_p = 1`` N/m, ``k_c = 1``
    N/m, ``c = 0`` N s/m; ``v0 = 1`` m/s; ``friction`` (one law for every block, default
    ``InverseVelocity(static=1, delta=3)``, or one per block); ``forces``.

    **Parameter names:** ``v0``; a field given as one number is one parameter (``m``,
    ``k_c``, ...: sweeping it changes every block), a tuple gives one per entry
    (``m_1 .. m_n``, ``k_c_1 .. k_c_{n-1}``); a shared law's fields (``static``,
    ``delta``), per-block laws' fields ``static_1 .. static_n``.

    **Initial state:** ``x_j = 0.01 j`` m, ``x_j' = 0``.

    A chain of two blocks with ``m = (m1, m2)``, ``k_p = (k1, 0)``, ``k_c = k2`` and
    the paper's laws is the paper's system.
    """

    parameter_info: ClassVar = {
        "v0": _V0,
        "m": ParameterInfo("mass of block", "kg", lower=0.0, lower_open=True),
        "k_c": ParameterInfo("stiffness of the coupling spring", **_STIFF),
        "k_p": ParameterInfo("stiffness of the leaf spring", **_STIFF),
        "c": ParameterInfo("damping coefficient of block", **_DAMP),
    }
    blocks: int = eqx.field(static=True)
    v0: float = 1.0
    m: float | tuple = 1.0
    k_c: float | tuple = 1.0
    k_p: float | tuple = 1.0
    c: float | tuple = 0.0
    friction_law: AbstractFriction | tuple[AbstractFriction, ...] = InverseVelocity()
    forces: tuple[AbstractForce, ...] = ()

    def __init__(
        self,
        n: int = 5,
        *,
        v0: float = 1.0,
        m=1.0,
        k_c=1.0,
        k_p=1.0,
        c=0.0,
        friction=_INVERSE,
        forces=(),
    ):
        if not (isinstance(n, int | np.integer) and not isinstance(n, bool) and n >= 1):
            raise ValueError(f"`n` (the number of blocks) must be a positive integer, got {n!r}.")
        self.blocks = int(n)
        self.v0 = v0
        self.m = scalar_or_tuple("m", m, self.blocks)
        self.k_p = scalar_or_tuple("k_p", k_p, self.blocks)
        self.c = scalar_or_tuple("c", c, self.blocks)
        self.k_c = scalar_or_tuple("k_c", k_c, self.blocks - 1)
        self.friction_law = friction_argument(friction, self.blocks)
        self.forces = forces_tuple(forces, self.blocks)

    def __repr__(self):
        v = ("v0", self.v0, 1.0), ("m", self.m, 1.0), ("k_c", self.k_c, 1.0)
        v += ("k_p", self.k_p, 1.0), ("c", self.c, 0.0)
        laws = ("friction", self.friction_law, _INVERSE), ("forces", self.forces, ())
        return constructor_repr(self, (self.blocks,), v + laws)

    @property
    def n(self) -> int:
        return self.blocks

    def masses(self):
        return per_mass(self.m, self.n)

    def applied_forces(self, t, x, v):
        n = self.n
        force = -per_mass(self.k_p, n) * x - per_mass(self.c, n) * v
        if n > 1:
            pull = per_mass(self.k_c, n - 1) * (x[1:] - x[:-1])  # spring j between j, j+1
            zero = jnp.zeros((1,), x.dtype)
            force = force + jnp.concatenate([pull, zero]) - jnp.concatenate([zero, pull])
        return force + extra_forces(self.forces, t, x, v)

    def initial_state(self):
        state = []
        for j in range(1, self.n + 1):
            state += [0.01 * j, 0.0]
        return tuple(state)


class BeltSystem(AbstractLawsAndForcesSystem):
    r"""``n`` masses with a general linear stiffness and damping, given as matrices.

    .. math:: M x'' = -K x - C x' + f(t, x, x') + T(v_0 - x')

    **Arguments:** ``m`` (``n`` masses [kg]; one parameter ``m_i`` each, or a single
    number ``m`` for every mass when ``n`` is given), ``stiffness`` ``K`` (``n x n``
    [N/m]), ``damping`` ``C`` (``n x n`` [N s/m], default none), ``v0`` [m/s],
    ``friction`` (one law or one per mass), ``forces``, ``initial`` (the initial state,
    default every ``x_i = 0.01``, ``x_i' = 0``). The matrices are fixed data (traced,
    not parameters: to sweep a spring, use
    :class:`~stickslip_jax.models.SpringBlockChain` or a subclass of your own).
    """

    parameter_info: ClassVar = {"v0": _V0, "m": _MASS}
    v0: float = 1.0
    m: float | tuple = 1.0
    stiffness: np.ndarray = None  # type: ignore[assignment]
    damping: np.ndarray = None  # type: ignore[assignment]
    friction_law: AbstractFriction | tuple[AbstractFriction, ...] = Coulomb()
    forces: tuple[AbstractForce, ...] = ()
    initial: tuple[float, ...] = eqx.field(static=True, default=())

    def __init__(
        self,
        stiffness,
        *,
        m=1.0,
        damping=None,
        v0: float = 1.0,
        friction=_COULOMB,
        forces=(),
        initial=None,
    ):
        K = np.asarray(stiffness, np.float64)
        if K.ndim != 2 or K.shape[0] != K.shape[1] or K.shape[0] < 1 or not np.all(np.isfinite(K)):
            raise ValueError(f"`stiffness` must be a finite square matrix, got {stiffness!r}.")
        n = K.shape[0]
        C = np.zeros_like(K) if damping is None else np.asarray(damping, np.float64)
        if C.shape != K.shape or not np.all(np.isfinite(C)):
            raise ValueError(f"`damping` must be a finite {n} x {n} matrix, got {damping!r}.")
        self.stiffness, self.damping = K, C
        self.v0 = v0
        self.m = scalar_or_tuple("m", m, n)
        self.friction_law = friction_argument(friction, n)
        self.forces = forces_tuple(forces, n)
        if initial is None:
            initial = (0.01, 0.0) * n
        initial = tuple(float(v) for v in np.asarray(initial, np.float64).reshape(-1))
        if len(initial) != 2 * n:
            raise ValueError(f"`initial` must have 2 n = {2 * n} entries, got {len(initial)}.")
        self.initial = initial

    def __repr__(self):
        n = self.n
        damping = None if not np.any(self.damping) else self.damping
        v = ("m", self.m, 1.0), ("damping", damping, None), ("v0", self.v0, 1.0)
        laws = ("friction", self.friction_law, _COULOMB), ("forces", self.forces, ())
        initial = ("initial", self.initial, (0.01, 0.0) * n)
        return constructor_repr(self, (self.stiffness,), (*v, *laws, initial))

    @property
    def n(self) -> int:
        return int(np.shape(self.stiffness)[0])

    def masses(self):
        return per_mass(self.m, self.n)

    def applied_forces(self, t, x, v):
        K = jnp.asarray(self.stiffness, x.dtype)
        C = jnp.asarray(self.damping, x.dtype)
        return -(K @ x) - C @ v + extra_forces(self.forces, t, x, v)

    def initial_state(self):
        return self.initial
