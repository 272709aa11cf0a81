"""The built-in indicators by name, and the resolution of ``indicators=`` arguments.

A string selects a built-in indicator, an :class:`AbstractIndicator` instance (a
built-in with options, or a user's own subclass) is used as it is; anything else is a
``TypeError``, an unknown name a ``ValueError``: nothing is silently dropped (the
pattern of xarray's backend plugins).
"""

from __future__ import annotations

from collections.abc import Iterable

from ._base import AbstractIndicator, Variable
from ._ensemble import EnsembleTest
from ._lyapunov import LyapunovExponent
from ._maxima import MaximaIndicator
from ._orbit import OrbitTest
from ._twin import TwinTest
from ._zero_one import ZeroOneTest

__all__ = [
    "INDICATOR_NAMES",
    "indicator_variables",
    "indicators_config",
    "resolve_indicators",
]

_BUILTIN: dict[str, type[AbstractIndicator]] = {
    "twin": TwinTest,
    "lyapunov": LyapunovExponent,
    "orbit": OrbitTest,
    "zero_one": ZeroOneTest,
    "ensemble": EnsembleTest,
    "maxima": MaximaIndicator,
}

#: Names of the built-in indicators, in the order they are computed and listed.
INDICATOR_NAMES: tuple[str, ...] = tuple(_BUILTIN)


def resolve_indicators(
    indicators: str | AbstractIndicator | Iterable[str | AbstractIndicator],
    *,
    t_transient: float,
    t_end: float,
    dtype,
    reserved: Iterable[str] = (),
) -> tuple[AbstractIndicator, ...]:
    """Check ``indicators`` (a name, an instance, or a sequence of them) and fill their
    defaults.

    Returns the resolved indicators: the built-in ones in the order of
    ``INDICATOR_NAMES``, then the others in the order given. Raises a ``ValueError``
    for an unknown name, a repeated indicator, an invalid option or a variable name
    used twice (also against ``reserved``, the sweep's own variables), and a
    ``TypeError`` for anything that is neither a name nor an ``AbstractIndicator``.
    """
    if isinstance(indicators, str | AbstractIndicator):
        indicators = (indicators,)
    try:
        items = tuple(indicators)
    except TypeError as e:
        raise TypeError(
            f"`indicators` must be a name from {INDICATOR_NAMES}, an AbstractIndicator, or a "
            f"sequence of them, got {indicators!r}."
        ) from e
    if not items:
        raise ValueError(f"`indicators` must name at least one of {INDICATOR_NAMES}.")
    found: dict[str, AbstractIndicator] = {}
    for item in items:
        if isinstance(item, str):
            if item not in _BUILTIN:
                raise ValueError(
                    f"unknown indicator {item!r} in `indicators`; the built-in ones are "
                    f"{', '.join(INDICATOR_NAMES)} (or pass an AbstractIndicator instance)."
                )
            item = _BUILTIN[item]()
        elif not isinstance(item, AbstractIndicator):
            raise TypeError(
                f"`indicators` entries must be names from {INDICATOR_NAMES} or "
                f"stickslip_jax.AbstractIndicator instances, got {item!r} "
                f"({type(item).__name__})."
            )
        if item.name in found:
            raise ValueError(f"`indicators` names {item.name!r} more than once.")
        found[item.name] = item.resolve(t_transient=t_transient, t_end=t_end, dtype=dtype)
    ordered = [found[n] for n in INDICATOR_NAMES if n in found]
    ordered += [ind for n, ind in found.items() if n not in _BUILTIN]
    seen = {name: "the sweep" for name in reserved}
    for ind in ordered:
        for var in ind.variables():
            if var.name in seen:
                raise ValueError(
                    f"indicator {ind.name!r} declares the variable {var.name!r}, which "
                    f"{seen[var.name]} already has."
                )
            seen[var.name] = f"indicator {ind.name!r}"
    return tuple(ordered)


def indicators_config(indicators: tuple[AbstractIndicator, ...]) -> dict[str, object]:
    """The indicators and their options as netCDF/JSON-safe configuration entries."""
    config: dict[str, object] = {"indicators": ",".join(ind.name for ind in indicators)}
    for ind in indicators:
        config.update(ind.config())
    return config


def indicator_variables(indicators: tuple[AbstractIndicator, ...]) -> dict[str, Variable]:
    """Every variable of ``indicators`` by name."""
    return {v.name: v for ind in indicators for v in ind.variables()}
