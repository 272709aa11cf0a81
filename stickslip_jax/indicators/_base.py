"""The indicator protocol: what a chaos indicator declares and computes for one point.

An indicator is an :class:`AbstractIndicator`: its options (fields), the data variables
it adds to the Dataset (:class:`Variable`), and :meth:`AbstractIndicator.compute`,
which takes the :class:`PointContext` of one grid point (the system, the resolved
protocol and numerics, the nominal solve's amplitudes and, when the indicator uses it,
the shared twin solve) and returns its outputs. The batch vmaps it with everything
else. The built-in ones are the paper's twin test (``"twin"``), Benettin's largest
Lyapunov exponent (``"lyapunov"``), the phase-aware orbit test (``"orbit"``) and the 0-1
test (``"zero_one"``); a user's subclass is used as it is.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from ..models import AbstractBeltSystem
from ..numerics import Args, ResolvedNumerics, ResolvedProtocol, SolveOutput

__all__ = [
    "AbstractIndicator",
    "PointContext",
    "Variable",
    "flags",
    "integer",
    "number",
    "safe_ratio",
]


def flags(meanings: tuple[str, ...]) -> dict:
    """CF ``flag_values`` / ``flag_meanings`` of a categorical variable."""
    return {
        "flag_values": np.arange(len(meanings), dtype=np.int8),
        "flag_meanings": " ".join(meanings),
    }


@dataclasses.dataclass(frozen=True)
class Variable:
    """A data variable an indicator adds to the Dataset.

    - ``name``; ``attrs``: CF attributes (``long_name`` and ``units`` at least).
    - ``per_oscillator``: whether it has the ``oscillator`` dimension (a trailing axis
      of size ``n`` in the indicator's output), else one value per point.
    - ``kind``: ``"float"`` (NaN where the point's solves failed), ``"flag"`` (0/1 or
      another small category, int8, 0 where they failed), or ``"status"`` (a status
      flag of the indicator's own solve, never masked).
    """

    name: str
    attrs: dict
    per_oscillator: bool
    kind: str = "float"

    def __post_init__(self):
        if self.kind not in ("float", "flag", "status"):
            raise ValueError(f"Variable {self.name!r}: unknown kind {self.kind!r}.")
        if "long_name" not in self.attrs or "units" not in self.attrs:
            raise ValueError(f"Variable {self.name!r} needs `long_name` and `units` attributes.")


class PointContext(eqx.Module):
    """What an indicator sees of one grid point (inside the vmapped batch).

    - ``system``: the system at this point (parameters are scalars).
    - ``protocol``, ``numerics``: resolved (traced) options.
    - ``args``: the solver arguments of the protocol's solves (window, band).
    - ``amplitude``: ``A_i`` of the nominal solve, shape ``(n,)`` [m].
    - ``twin``: the shared nominal-plus-twin solve (``acc`` is ``max |x_i - x~_i|``
      over the window, ``ys`` its samples at ``twin_times``), or ``None`` when no
      selected indicator uses it.
    """

    system: AbstractBeltSystem
    protocol: ResolvedProtocol
    numerics: ResolvedNumerics
    args: Args
    amplitude: Float[Array, " n"]
    twin: SolveOutput | None


class AbstractIndicator(eqx.Module):
    """A chaos indicator: its options, its variables and its per-point computation.

    Subclasses define the class variables ``name`` (the string that selects it in
    ``classify_grid(..., indicators=...)`` and prefixes its configuration) and
    ``uses_twin`` (whether it reads the shared twin solve), and implement
    :meth:`resolve`, :meth:`config`, :meth:`variables`, :meth:`twin_times` and
    :meth:`compute`. Float options become traced arrays in :meth:`resolve` (a new
    value never recompiles); integer and string options are static.
    """

    name: eqx.AbstractClassVar[str]
    uses_twin: eqx.AbstractClassVar[bool]

    @abc.abstractmethod
    def resolve(self, *, t_transient: float, t_end: float, dtype: np.dtype) -> AbstractIndicator:
        """Check the options and fill the defaults; floats as arrays of ``dtype``."""

    @abc.abstractmethod
    def config(self) -> dict[str, object]:
        """The options as netCDF/JSON-safe values (keys prefixed with the name)."""

    @abc.abstractmethod
    def variables(self) -> tuple[Variable, ...]:
        """The data variables :meth:`compute` returns, with their CF attributes."""

    @abc.abstractmethod
    def twin_times(self, protocol: ResolvedProtocol) -> Array | None:
        """Times at which to save the twin solve for :meth:`compute`, or ``None``."""

    @abc.abstractmethod
    def compute(self, point: PointContext) -> dict[str, Array]:
        """The outputs of one point, one array per variable of :meth:`variables`."""


def number(owner: str, name: str, value, *, positive=True, allow_zero=False) -> float:
    """An option as a finite float (positive, or non-negative with ``allow_zero``)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{owner}: `{name}` must be a number, got {value!r}.") from e
    ok = math.isfinite(v) and (v > 0 or (allow_zero and v == 0) or not positive)
    if not ok:
        req = "non-negative" if allow_zero else "positive"
        raise ValueError(f"{owner}: `{name}` must be {req} and finite, got {value!r}.")
    return v


def integer(owner: str, name: str, value: Any, minimum: int) -> int:
    """An option as an integer of at least ``minimum``."""
    if not (isinstance(value, int | np.integer) and not isinstance(value, bool)):
        raise ValueError(f"{owner}: `{name}` must be an integer, got {value!r}.")
    if value < minimum:
        raise ValueError(f"{owner}: `{name}` must be at least {minimum}, got {value!r}.")
    return int(value)


def safe_ratio(num, den):
    """``num / den``; 0 where both are 0 and ``inf`` where only ``den`` is."""
    import jax.numpy as jnp

    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1), jnp.where(num > 0, jnp.inf, 0))
