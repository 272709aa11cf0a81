"""The arguments of the built-in systems' constructors: checks, conversions and the
``repr`` that shows them (the constructors' names, not the fields': a chain's ``n`` and
``friction``, stored as ``blocks`` and ``friction_law``)."""

from __future__ import annotations

import functools
from collections.abc import Sequence

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._base import AbstractForce, AbstractFriction
from ._forces import CubicSpring, HarmonicForcing

__all__ = [
    "constructor_repr",
    "extra_forces",
    "forces_depend_on_time",
    "forces_tuple",
    "friction_argument",
    "scalar_or_tuple",
    "shortest_time_scale",
]


def forces_tuple(forces, n: int) -> tuple[AbstractForce, ...]:
    if forces is None:
        return ()
    forces = tuple(forces) if isinstance(forces, tuple | list) else (forces,)
    for f in forces:  # a class or a name given instead is refused here, not iterated
        if not isinstance(f, AbstractForce):
            raise TypeError(
                "`forces` must be stickslip_jax.models.AbstractForce instances (e.g. "
                f"models.HarmonicForcing(F=0.3)), got {f!r}."
            )
        if isinstance(f, HarmonicForcing | CubicSpring) and f.mass is not None and f.mass > n:
            raise ValueError(
                f"{type(f).__name__}(mass={f.mass}) acts on mass {f.mass}, but the system "
                f"has {n} mass(es): use 1 .. {n}, or mass=None for every mass."
            )
    return forces


def friction_argument(friction, n: int):
    if isinstance(friction, AbstractFriction):
        return friction
    if isinstance(friction, Sequence) and not isinstance(friction, str):
        laws = tuple(friction)
        if len(laws) != n or not all(isinstance(f, AbstractFriction) for f in laws):
            raise TypeError(
                f"`friction` must be one friction law for every mass or a sequence of {n} "
                f"laws (stickslip_jax.models.AbstractFriction), got {friction!r}."
            )
        return laws
    raise TypeError(
        "`friction` must be a friction law (a stickslip_jax.models.AbstractFriction, e.g. "
        f"models.Coulomb(...)) or one per mass, got {friction!r}."
    )


def scalar_or_tuple(name: str, value, length: int):
    """A number, or a sequence of ``length`` numbers as a tuple of floats."""
    if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str):
        values = tuple(float(v) for v in np.asarray(value, np.float64).reshape(-1))
        if len(values) != length:
            raise ValueError(f"`{name}` must be one number or {length} numbers, got {value!r}.")
        return values
    return value


def extra_forces(forces: tuple[AbstractForce, ...], t, x, v):
    total = jnp.zeros_like(x)
    for f in forces:
        total = total + f(t, x, v)
    return total


def forces_depend_on_time(forces: tuple[AbstractForce, ...]) -> bool:
    """Whether any of ``forces`` depends on ``t`` itself (``AbstractForce.explicit_time``)."""
    return any(type(f).explicit_time for f in forces)


def shortest_time_scale(forces: tuple[AbstractForce, ...]):
    """The shortest :meth:`AbstractForce.time_scale` of ``forces``, or ``None``."""
    scales = [s for s in (f.time_scale() for f in forces) if s is not None]
    return functools.reduce(jnp.minimum, scales) if scales else None


def _plain(value) -> bool:
    """A Python number or a tuple of them (not an array or a tracer, whose ``==`` is an
    array)."""
    if type(value) is tuple:
        return all(type(v) in (int, float) for v in value)
    return type(value) in (int, float)


def _is_default(value, default) -> bool:
    return value is default or (_plain(value) and _plain(default) and value == default)


def _argument_repr(value) -> str:
    if isinstance(value, np.ndarray):  # fixed data (a matrix): its values, as a list
        return repr(value.tolist())
    return eqx.tree_pformat(value)


def constructor_repr(obj, positional: Sequence, keywords: Sequence[tuple[str, object, object]]):
    """``Name(positional..., keyword=value, ...)`` as the constructor takes them, the
    keywords whose value is their default left out (``keywords``: ``(name, value,
    default)``)."""
    parts = [_argument_repr(v) for v in positional]
    parts += [f"{k}={_argument_repr(v)}" for k, v, d in keywords if not _is_default(v, d)]
    return f"{type(obj).__name__}({', '.join(parts)})"
