"""The indicator protocol: what a chaos indicator declares and computes for one point.

An indicator is an :class:`AbstractIndicator`: its options (fields), the data variables
it adds to the Dataset (:class:`Variable`), and :meth:`AbstractIndicator.compute`,
which takes the :class:`PointContext` of one grid point (the system, the resolved
protocol and numerics, the nominal solve's amplitudes and, when the indicator uses it,
the shared twin solve) and returns its outputs. The batch vmaps it with everything
else. An :class:`AbstractMonitoringIndicator` also folds a monitor of its own into the
nominal solve (a reduction inside the solver loop, e.g. the local maxima of ``x_i``);
its final accumulator reaches :meth:`~AbstractIndicator.compute` as
``PointContext.monitors[name]``. The built-in ones are the paper's twin test
(``"twin"``), Benettin's largest Lyapunov exponent (``"lyapunov"``), the phase-aware
orbit test (``"orbit"``), the 0-1 test (``"zero_one"``) and the orbit-diagram maxima
with their periodicity (``"maxima"``); a user's subclass is used as it is.
"""

import abc
import dataclasses
import math
from typing import Any

import equinox as eqx
import numpy as np
from jaxtyping import Array, Float

from ..models import AbstractBeltSystem
from ..numerics import (
    STATUS_MEANINGS,
    AbstractMonitor,
    Args,
    ResolvedNumerics,
    ResolvedProtocol,
    SolveOutput,
)

__all__ = [
    "AbstractIndicator",
    "AbstractMonitoringIndicator",
    "PointContext",
    "Variable",
    "failed_attrs",
    "flags",
    "integer",
    "number",
    "safe_ratio",
    "status_variable",
]


def flags(meanings: tuple[str, ...]) -> dict:
    """CF ``flag_values`` / ``flag_meanings`` of a categorical variable."""
    return {
        "flag_values": np.arange(len(meanings), dtype=np.int8),
        "flag_meanings": " ".join(meanings),
    }


#: What a variable holds at a failed point (``status != 0``), by kind.
_FAILED_NOTE = {
    "float": "NaN where status != 0 (a failed point)",
    "flag": "0 where status != 0 (a failed point: the 0 is no result); select status == 0",
    "count": "0 where status != 0 (a failed point: the 0 is no result); select status == 0",
}


def failed_attrs(kind: str, own_status: str) -> dict:
    """CF ``ancillary_variables`` and ``comment`` of a variable of ``kind`` that an
    indicator's own solve (status variable ``own_status``) also leaves without a result:
    its placeholder marks ``status != 0`` *or* ``own_status != 0``."""
    failed = f"status != 0 or {own_status} != 0"
    comment = {
        "float": f"NaN where {failed} (a failed solve)",
        "flag": f"0 where {failed} (a failed solve: the 0 is no result); select "
        f"status == 0 and {own_status} == 0",
    }[kind]
    return {"ancillary_variables": f"status {own_status}", "comment": comment}


@dataclasses.dataclass(frozen=True)
class Variable:
    """A data variable an indicator adds to the Dataset.

    - ``name``; ``attrs``: CF attributes (``long_name`` and ``units`` at least).
    - ``per_oscillator``: whether it has the ``oscillator`` dimension (a trailing axis
      of size ``n`` in the indicator's output), else one value per point.
    - ``kind``: ``"float"`` (NaN where the point's solves failed), ``"flag"`` (a small
      category, ``int8``, 0 where they failed), ``"count"`` (an ``int32`` count, 0
      where they failed), or ``"status"`` (a status flag of the indicator's own solve,
      never masked).
    - ``trailing``: ``(dimension name, size)`` of one more trailing axis (after
      ``oscillator`` when there is one), e.g. ``("maximum", 64)`` for a fixed-size
      buffer per point; ``None`` (default) for none.
    """

    name: str
    attrs: dict
    per_oscillator: bool
    kind: str = "float"
    trailing: tuple[str, int] | None = None

    def __post_init__(self):
        if self.kind not in ("float", "flag", "count", "status"):
            raise ValueError(f"Variable {self.name!r}: unknown kind {self.kind!r}.")
        if "long_name" not in self.attrs or "units" not in self.attrs:
            raise ValueError(f"Variable {self.name!r} needs `long_name` and `units` attributes.")
        if self.kind in _FAILED_NOTE:  # CF: where a failed point's placeholder is told
            extra = {"ancillary_variables": "status", "comment": _FAILED_NOTE[self.kind]}
            object.__setattr__(self, "attrs", {**extra, **self.attrs})
        if self.trailing is not None:
            ok = (
                isinstance(self.trailing, tuple)
                and len(self.trailing) == 2
                and isinstance(self.trailing[0], str)
                and self.trailing[0] not in ("", "oscillator")
                and isinstance(self.trailing[1], int | np.integer)
                and not isinstance(self.trailing[1], bool)
                and self.trailing[1] > 0
            )
            if not ok:
                raise ValueError(
                    f"Variable {self.name!r}: `trailing` must be (dimension name, positive "
                    f"size) with a name other than 'oscillator', got {self.trailing!r}."
                )

    def trailing_shape(self, n: int) -> tuple[int, ...]:
        """The shape of one point's value for ``n`` oscillators."""
        extra = () if self.trailing is None else (int(self.trailing[1]),)
        return ((n,) if self.per_oscillator else ()) + extra

    def trailing_dims(self) -> tuple[str, ...]:
        """The dimension names after the grid's."""
        extra = () if self.trailing is None else (self.trailing[0],)
        return (("oscillator",) if self.per_oscillator else ()) + extra


def status_variable(name: str, long_name: str) -> Variable:
    """The :class:`Variable` of a solve's status flag (``numerics.STATUS_MEANINGS``, one
    per point, ``kind="status"``: never masked), e.g. an indicator's own solve."""
    return Variable(
        name,
        {"long_name": long_name, "units": "1", **flags(STATUS_MEANINGS)},
        per_oscillator=False,
        kind="status",
    )


class PointContext(eqx.Module):
    """What an indicator sees of one grid point (inside the vmapped batch).

    - ``system``: the system at this point (parameters are scalars).
    - ``protocol``, ``numerics``: resolved (traced) options.
    - ``args``: the solver arguments of the protocol's solves (window, band).
    - ``amplitude``: ``A_i`` of the nominal solve, shape ``(n,)`` [m].
    - ``twin``: the shared nominal-plus-twin solve (``acc`` is ``max |x_i - x~_i|``
      over the window, ``ys`` its samples at ``twin_times``), or ``None`` when no
      selected indicator uses it.
    - ``monitors``: by indicator name, the final accumulator of the nominal solve's
      monitor of each :class:`AbstractMonitoringIndicator` (empty without one).
    """

    system: AbstractBeltSystem
    protocol: ResolvedProtocol
    numerics: ResolvedNumerics
    args: Args
    amplitude: Float[Array, " n"]
    twin: SolveOutput | None
    monitors: dict = eqx.field(default_factory=dict)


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
    def resolve(self, *, t_transient: float, t_end: float, dtype: np.dtype) -> "AbstractIndicator":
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


class AbstractMonitoringIndicator(AbstractIndicator):
    """An indicator that also folds a monitor of its own into the nominal solve.

    :meth:`nominal_monitor` gives an :class:`~stickslip_jax.numerics.AbstractMonitor`
    whose accumulator is a flat ``dict`` of arrays; it runs beside the nominal solve's
    own reductions (same steps, no stored trajectory; they are unchanged by it), and
    its final accumulator reaches :meth:`~AbstractIndicator.compute` as
    ``point.monitors[self.name]``. Its ``adjust_state`` must not change the state (the
    nominal trajectory is everyone's).
    """

    @abc.abstractmethod
    def nominal_monitor(self) -> AbstractMonitor:
        """The monitor to fold into the nominal solve."""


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
