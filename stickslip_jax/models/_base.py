"""The abstract model classes: friction laws, extra forces and belt-driven systems.

A *system* is ``n`` masses riding on a belt that moves at ``v0``; mass ``i`` has
position ``x_i`` and velocity ``x_i'``, feels the *applied* forces ``F_i(t, x, x')``
(springs, dampers, forcing: every force but the friction) and one friction contact
with the belt, at relative velocity ``w_i = v0 - x_i'``::

    m_i x_i'' = F_i(t, x, x') + T_i(w_i)

A contact is a friction law (:class:`AbstractFriction`): a static limit ``F_s,i`` and a
kinetic law ``T_i(w)``. With ``w_i = 0`` the mass sticks (``x_i' = v0``) while
``|F_i| <= F_s,i`` and slips, in the direction of ``F_i``, once ``|F_i| > F_s,i``. The
mass matrix is diagonal, so whether mass ``i`` can stick depends on ``F_i`` alone.

The numerical method (smoothing band plus sticking projection,
``stickslip_jax.numerics``) and every analysis use only the methods declared here, so
they work on any subclass: the built-in systems of ``stickslip_jax.models`` and a
user's own.
"""

import abc
import dataclasses
from collections.abc import Mapping
from typing import Any, ClassVar

import equinox as eqx
import jax.numpy as jnp
import jax.tree_util as jtu
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from ._parameters import Parameter, ParameterInfo, check_fields, is_concrete
from ._time_scale import declares, warn_without_time_scale

__all__ = ["AbstractBeltSystem", "AbstractForce", "AbstractFriction", "per_mass"]


class AbstractFriction(eqx.Module):
    """A friction law of one contact: a static limit and a kinetic law.

    Subclasses declare their parameters (float fields) in the class variable
    ``parameter_info`` (field name -> :class:`ParameterInfo`) and implement:

    - :meth:`static_limit`: the largest static friction force ``F_s >= 0`` [N];
    - :meth:`__call__`: the friction force ``T(w, s)`` [N] on the mass at relative
      velocity ``w = v0 - x'`` [m/s], written with ``s`` standing for ``sign(w)``. The
      solvers pass ``s = sign(w)`` away from ``w = 0`` and a regularisation of it in
      ``[-1, 1]`` near zero (``clip(w / band, -1, 1)`` in ``classify_grid``,
      ``tanh(w / eps)`` for gradients), so ``T`` must be continuous in ``w`` and ``s``
      and ``T(0+, 1) <= F_s``. A positive ``T`` drives the mass along the belt.

    Example, a user's own law written in a notebook cell::

        from typing import ClassVar

        class Linear(models.AbstractFriction):
            parameter_info: ClassVar = {
                "mu": models.ParameterInfo("friction level", "N", lower=0)
            }
            mu: float = 1.0

            def static_limit(self):
                return jnp.asarray(self.mu)

            def __call__(self, w, s=None):
                s = jnp.sign(w) if s is None else s
                return self.mu * s
    """

    parameter_info: eqx.AbstractClassVar[Mapping[str, ParameterInfo]]
    #: ``True`` declares ``static_limit() == T(0+, s=1)`` for *every* parameter value
    #: (the friction is continuous at break-away, as the paper's law, Stribeck and
    #: inverse velocity are): the classification then skips the break-away drop and the
    #: smooth path of ``amplitudes`` its plateau state (about 3x faster there). The
    #: default ``False`` is right for any law, only slower. A law that declares it
    #: while its values differ is refused by every function that takes its system.
    continuous_at_breakaway: ClassVar[bool] = False

    def __check_init__(self):
        check_fields(self, self.parameter_info)

    @abc.abstractmethod
    def static_limit(self) -> Float[Array, "..."]:
        """The largest static friction force ``F_s`` [N] (0: a frictionless contact)."""

    @abc.abstractmethod
    def __call__(self, w: Float[ArrayLike, "..."], s=None) -> Float[Array, "..."]:
        """The kinetic friction force ``T(w, s)`` [N]; ``s = None`` means ``sign(w)``."""


class AbstractForce(eqx.Module):
    """An extra smooth force on the masses, ``f(t, x, x')`` [N], shape ``(n,)``.

    Subclasses declare their parameters in ``parameter_info`` (as friction laws do) and
    implement ``__call__(t, x, v)`` for ``x, v`` of shape ``(n,)``. Examples:
    :class:`~stickslip_jax.models.HarmonicForcing`,
    :class:`~stickslip_jax.models.CubicSpring`.
    """

    parameter_info: eqx.AbstractClassVar[Mapping[str, ParameterInfo]]
    #: Whether the force depends on ``t`` itself (``True`` unless declared).
    explicit_time: ClassVar[bool] = True

    def __check_init__(self):
        check_fields(self, self.parameter_info)
        if type(self).explicit_time and not declares(type(self), AbstractForce, "time_scale"):
            warn_without_time_scale(self, AbstractForce, "explicit_time: ClassVar[bool] = False")

    @abc.abstractmethod
    def __call__(
        self, t: Float[ArrayLike, ""], x: Float[Array, " n"], v: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        """The force on every mass [N]."""

    def time_scale(self) -> Float[ArrayLike, ""] | None:
        """The time [s] within which the force, varying with ``t`` itself, can rise
        past a level and fall back: a forcing's period (``2 pi / Omega`` for
        :class:`~stickslip_jax.models.HarmonicForcing`); ``None`` (the default) when
        there is none or it is not known.

        While a mass sticks, its motion has no error for the step control to see, so
        the steps grow long, and a forcing can pass the static limit and come back
        inside one step. The solvers take steps of at most ``time_scale / 8``
        (:data:`stickslip_jax.numerics.STEPS_PER_TIME_SCALE`) and look for a break-away
        at 7 interior times of each and between them, so a forcing with a time scale
        is resolved; declare it for a periodic or pulsed force of your own (a
        monotone force, a ramp, needs none: return ``None``). A force class with
        ``explicit_time`` that defines no ``time_scale`` gets a
        :class:`TimeScaleWarning` when its first instance is made.
        """
        return None


def per_mass(value, n: int) -> Float[Array, " n"]:
    """A field given as one value for every mass, or as a tuple of ``n``, as ``(n,)``."""
    if isinstance(value, tuple):
        if len(value) != n:
            raise ValueError(f"expected {n} values, got {len(value)}")
        return jnp.stack([jnp.asarray(v) for v in value])
    return jnp.broadcast_to(jnp.asarray(value), (n,))


def _stacked_law(laws: tuple[AbstractFriction, ...]) -> AbstractFriction | None:
    """One law with ``(n,)`` fields for ``n`` laws of the same class and static
    configuration (evaluated once on ``(n,)`` arrays), else ``None``."""
    first = laws[0]
    treedef = jtu.tree_structure(first)
    if any(type(law) is not type(first) or jtu.tree_structure(law) != treedef for law in laws):
        return None
    return jtu.tree_map(lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]), *laws)


class AbstractBeltSystem(eqx.Module):
    """``n`` masses on a belt moving at ``v0``, each with one friction contact.

    **To write a system**, subclass and implement ``n`` (the number of masses),
    :meth:`belt_velocity`, :meth:`masses`, :meth:`applied_forces`, :meth:`friction`
    and :meth:`initial_state`, and declare the scalar float fields that are
    parameters in the class variable ``parameter_info``. Fields holding a friction law
    (or a tuple of one law per mass) and extra forces (an :class:`AbstractForce` or a
    tuple of them) contribute their own parameters (see :meth:`parameters` for the
    names). Every analysis of the package works on it.

    A parameter field may hold one number for every mass or a tuple of values (e.g.
    one per mass); a tuple's entries are separate parameters named ``<field>_<k>``,
    ``k = 1, 2, ...``.
    """

    parameter_info: eqx.AbstractClassVar[Mapping[str, ParameterInfo]]

    def __check_init__(self):
        check_fields(self, self.parameter_info)
        if not declares(type(self), AbstractBeltSystem, "explicit_time_dependence", "time_scale"):
            warn_without_time_scale(
                self, AbstractBeltSystem, "explicit_time_dependence() returning False"
            )

    # -- what a subclass defines --------------------------------------------------------

    @property
    @abc.abstractmethod
    def n(self) -> int:
        """The number of masses (a Python int)."""

    @abc.abstractmethod
    def belt_velocity(self) -> Float[Array, ""]:
        """The belt velocity ``v0`` [m/s]."""

    @abc.abstractmethod
    def masses(self) -> Float[Array, " n"]:
        """The masses ``m_i`` [kg]."""

    @abc.abstractmethod
    def applied_forces(
        self, t: Float[ArrayLike, ""], x: Float[Array, " n"], v: Float[Array, " n"]
    ) -> Float[Array, " n"]:
        """Every force on the masses but the friction, ``F_i(t, x, x')`` [N]."""

    @abc.abstractmethod
    def friction(self) -> AbstractFriction | tuple[AbstractFriction, ...]:
        """The contacts: one law for every mass, or a tuple of ``n`` laws."""

    @abc.abstractmethod
    def initial_state(self) -> tuple[float, ...]:
        """The default initial state ``(x_1, x_1', ..., x_n, x_n')`` [m, m/s]."""

    def explicit_time_dependence(self) -> bool:
        """Whether :meth:`applied_forces` depends on ``t`` itself (plain Python; ``True``
        unless a subclass says otherwise): then a step that ends with a mass held also
        checks its static limit inside the step (``numerics._field.hidden_breakaway``)."""
        return True

    def time_scale(self) -> Float[ArrayLike, ""] | None:
        """The shortest time scale [s] of the forces that depend on ``t`` itself (see
        :meth:`AbstractForce.time_scale`), or ``None`` (the default: none, or not
        known). The solvers' steps are at most ``time_scale / 8``. The built-in systems
        give the shortest of their extra forces'; a system of your own whose
        :meth:`applied_forces` include a periodic forcing returns its period. A system
        class that defines neither this nor :meth:`explicit_time_dependence` gets a
        :class:`TimeScaleWarning` when its first instance is made."""
        return None

    # -- derived (the same for every system) --------------------------------------------

    def state_names(self) -> tuple[str, ...]:
        """``("x1", "v1", ..., "xn", "vn")``: the components of the state."""
        return tuple(f"{c}{i}" for i in range(1, self.n + 1) for c in ("x", "v"))

    def static_limits(self) -> Float[Array, " n"]:
        """The static friction limits ``F_s,i`` [N]."""
        laws = self.friction()
        if isinstance(laws, AbstractFriction):
            return jnp.broadcast_to(laws.static_limit(), (self.n,))
        stacked = _stacked_law(laws)
        if stacked is not None:
            return jnp.broadcast_to(stacked.static_limit(), (self.n,))
        return jnp.stack([jnp.asarray(law.static_limit()) for law in laws])

    def friction_forces(self, w: Float[Array, " n"], s: Float[Array, " n"]) -> Float[Array, " n"]:
        """The kinetic friction forces ``T_i(w_i, s_i)`` [N] of every contact."""
        laws = self.friction()
        if isinstance(laws, AbstractFriction):
            return jnp.broadcast_to(laws(w, s), (self.n,))
        stacked = _stacked_law(laws)
        if stacked is not None:
            return jnp.broadcast_to(stacked(w, s), (self.n,))
        return jnp.stack([jnp.asarray(law(w[i], s[i])) for i, law in enumerate(laws)])

    def parameters(self) -> dict[str, Parameter]:
        """Every parameter of the system, by name, in a fixed order.

        The names: the system's own fields (``parameter_info``) first, a tuple field
        ``f`` as ``f_1, f_2, ...``; then the friction law's fields (one law for every
        mass: the field names, e.g. ``static``; a tuple of laws: ``static_1``,
        ``static_2``, ...); then the extra forces' fields (suffixed ``_1``, ``_2``, ...
        by force only where two forces would share a name). Two parameters with the
        same name raise a ``ValueError``.
        """
        out: dict[str, Parameter] = {}

        def add(name, info, where, long_name, at_most=None):
            if name in out:
                raise ValueError(
                    f"{type(self).__name__}: two parameters would be named {name!r}; "
                    "rename a field of your friction law or force."
                )
            out[name] = Parameter(name, long_name, info.units, info, where, at_most)

        def add_fields(obj_where, info_map, suffix="", what=""):
            for field, info in info_map.items():
                value = getattr(obj_where(self), field)
                if isinstance(value, tuple):
                    for k in range(len(value)):
                        add(
                            f"{field}{suffix}_{k + 1}",
                            info,
                            lambda s, f=field, k=k: getattr(obj_where(s), f)[k],
                            f"{info.long_name} {k + 1}{what}",
                            None if info.at_most is None else f"{info.at_most}{suffix}_{k + 1}",
                        )
                else:
                    add(
                        f"{field}{suffix}",
                        info,
                        lambda s, f=field: getattr(obj_where(s), f),
                        f"{info.long_name}{what}",
                        None if info.at_most is None else f"{info.at_most}{suffix}",
                    )

        add_fields(lambda s: s, self.parameter_info)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            name = f.name
            if isinstance(value, AbstractFriction):
                what = "" if self.n == 1 else " (every contact)"
                add_fields(lambda s, a=name: getattr(s, a), value.parameter_info, what=what)
            elif (
                isinstance(value, tuple)
                and value
                and all(isinstance(v, AbstractFriction) for v in value)
            ):
                for k, law in enumerate(value):
                    add_fields(
                        lambda s, a=name, k=k: getattr(s, a)[k],
                        law.parameter_info,
                        suffix=f"_{k + 1}",
                        what=f", mass {k + 1}",
                    )
            elif isinstance(value, AbstractForce):
                add_fields(lambda s, a=name: getattr(s, a), value.parameter_info)
            elif (
                isinstance(value, tuple)
                and value
                and all(isinstance(v, AbstractForce) for v in value)
            ):
                names = [n for force in value for n in force.parameter_info]
                clash = len(names) != len(set(names))
                for k, force in enumerate(value):
                    add_fields(
                        lambda s, a=name, k=k: getattr(s, a)[k],
                        force.parameter_info,
                        suffix=f"_{k + 1}" if clash else "",
                        what=f" (force {k + 1})" if clash else "",
                    )
        return out

    def describe(self) -> dict[str, Any]:
        """The system as JSON-safe data: class, number of masses and parameter values."""
        from ._parameters import parameter_values

        values = {
            k: float(np.asarray(v)) if is_concrete(v) else None
            for k, v in parameter_values(self).items()
        }
        return {"class": type(self).__name__, "n": int(self.n), "parameters": values}
