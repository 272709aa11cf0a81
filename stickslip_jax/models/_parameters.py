"""Named scalar parameters of a model: metadata, lookup, replacement and checks.

Every sweepable number of a system (the belt speed, a mass, a spring, a friction law's
static force, a forcing amplitude) is a *parameter*: a scalar leaf of the system's
pytree with a name, a long name, units and validity bounds. A system lists them with
:meth:`~stickslip_jax.models.AbstractBeltSystem.parameters`; any of them can be a grid
axis of :func:`~stickslip_jax.classify_grid`.

The checks here are plain NumPy on concrete values, before anything is traced; each
error names the parameter.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import equinox as eqx
import jax
import numpy as np

__all__ = [
    "Parameter",
    "ParameterInfo",
    "check_fields",
    "check_parameter_values",
    "is_concrete",
    "parameter_values",
    "with_parameters",
]


def is_concrete(value) -> bool:
    """Whether ``value`` is a concrete number or array (not a JAX tracer)."""
    return not isinstance(value, jax.core.Tracer)


@dataclasses.dataclass(frozen=True)
class ParameterInfo:
    """What a model class declares about one of its scalar fields.

    - ``long_name``, ``units``: CF metadata (``units`` in UDUNITS form, ``"1"`` when
      dimensionless).
    - ``lower``, ``upper``: validity bounds (inclusive unless ``lower_open`` /
      ``upper_open``); values outside are refused with a ``ValueError``.
    - ``at_most``: the name of another field of the same object that bounds this one
      from above (e.g. a Coulomb law's kinetic force is at most its static force).
    """

    long_name: str
    units: str
    lower: float = -math.inf
    upper: float = math.inf
    lower_open: bool = False
    upper_open: bool = False
    at_most: str | None = None

    def bounds_text(self) -> str:
        lo = "(" if self.lower_open else "["
        hi = ")" if self.upper_open else "]"
        return f"{lo}{self.lower:g}, {self.upper:g}{hi}"

    def violations(self, values: np.ndarray) -> np.ndarray:
        """Mask of the values outside the bounds (or not finite)."""
        bad = ~np.isfinite(values)
        bad |= (values <= self.lower) if self.lower_open else (values < self.lower)
        bad |= (values >= self.upper) if self.upper_open else (values > self.upper)
        return bad


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A named parameter of a system (see ``AbstractBeltSystem.parameters``).

    - ``name``: the name used as a grid axis, a Dataset coordinate and a keyword.
    - ``long_name``, ``units``: CF metadata.
    - ``info``: the declaring class's :class:`ParameterInfo` (bounds).
    - ``where``: ``system -> leaf``, the location of the value in the system's pytree.
    - ``at_most``: the name of the parameter that bounds this one from above, if any.
    """

    name: str
    long_name: str
    units: str
    info: ParameterInfo
    where: Callable[[Any], Any] = dataclasses.field(repr=False, compare=False)
    at_most: str | None = None


def parameter_values(system) -> dict[str, Any]:
    """The current value of every parameter of ``system``, by name."""
    return {name: p.where(system) for name, p in system.parameters().items()}


def with_parameters(system, values: Mapping[str, Any]):
    """``system`` with the named parameters replaced by ``values`` (scalars, arrays or
    tracers). Unknown names raise a ``ValueError`` listing the valid ones."""
    params = system.parameters()
    unknown = [k for k in values if k not in params]
    if unknown:
        raise ValueError(
            f"{type(system).__name__} has no parameter(s) {unknown}; its parameters are "
            f"{', '.join(params)}."
        )
    if not values:
        return system
    names = list(values)
    return eqx.tree_at(
        lambda s: tuple(params[n].where(s) for n in names),
        system,
        replace=tuple(values[n] for n in names),
    )


def check_parameter_values(system, values: Mapping[str, Any]) -> None:
    """Check concrete parameter values (scalars or 1-D arrays) against the bounds of
    ``system``'s parameters; ``at_most`` relations are checked over the broadcast
    values. Raises a ``ValueError`` naming the parameter."""
    params = system.parameters()
    arrays: dict[str, np.ndarray] = {}
    for name, value in values.items():
        p = params[name]
        try:
            arr = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as e:
            raise ValueError(
                f"`{name}` must be a real number or a 1-D array, got {value!r}."
            ) from e
        bad = p.info.violations(arr)
        if np.any(bad):
            first = arr[bad].ravel()[0] if arr.ndim else float(arr)
            raise ValueError(
                f"`{name}` ({p.long_name}) must be finite and lie in "
                f"{p.info.bounds_text()} [{p.units}], got {first!r}."
            )
        arrays[name] = arr
    for name, p in params.items():
        if p.at_most is None or (name not in arrays and p.at_most not in arrays):
            continue
        # Grid axes are independent (a product grid), so every combination occurs.
        lo = arrays.get(name, np.asarray(p.where(system), np.float64))
        hi = arrays.get(p.at_most, np.asarray(params[p.at_most].where(system), np.float64))
        bad = np.max(lo) > np.min(hi)
        if np.any(bad):
            raise ValueError(
                f"`{name}` ({p.long_name}) must not exceed `{p.at_most}` "
                f"({params[p.at_most].long_name}); got {name} = {lo!r}, "
                f"{p.at_most} = {hi!r}."
            )


def check_fields(obj, info: Mapping[str, ParameterInfo]) -> None:
    """Check the concrete values of ``obj``'s declared fields against their bounds."""
    owner = type(obj).__name__
    fields = {f.name for f in dataclasses.fields(obj)}
    missing = [k for k in info if k not in fields]
    if missing:
        raise TypeError(f"{owner}.parameter_info names {missing}, which are not fields.")
    unset = [k for k in info if k not in vars(obj)]
    if unset:
        raise TypeError(
            f"{owner}: its `__init__` did not set the parameter field(s) {unset} (an "
            "`__init__` inherited from a built-in class sets that class's fields only). "
            "Write an `__init__` that sets every field, or subclass the abstract base "
            "class (e.g. models.AbstractBeltSystem) instead of a built-in one."
        )
    for name, spec in info.items():
        value = getattr(obj, name)
        items = value if isinstance(value, tuple) else (value,)
        for v in items:
            if not is_concrete(v):
                continue
            try:
                arr = np.asarray(v, dtype=np.float64)
            except (TypeError, ValueError) as e:
                raise ValueError(f"{owner}: `{name}` must be a real number, got {v!r}.") from e
            if np.any(spec.violations(arr)):
                raise ValueError(
                    f"{owner}: `{name}` ({spec.long_name}) must be finite and lie in "
                    f"{spec.bounds_text()} [{spec.units}], got {v!r}."
                )
        if spec.at_most is not None:
            hi = getattr(obj, spec.at_most)
            pairs = zip(items, hi if isinstance(hi, tuple) else (hi,) * len(items), strict=False)
            for lo_v, hi_v in pairs:
                if (
                    is_concrete(lo_v)
                    and is_concrete(hi_v)
                    and np.any(np.asarray(lo_v, np.float64) > np.asarray(hi_v, np.float64))
                ):
                    raise ValueError(
                        f"{owner}: `{name}` ({lo_v!r}) must not exceed `{spec.at_most}` ({hi_v!r})."
                    )
