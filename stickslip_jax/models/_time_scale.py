"""The warning for a force or system that may depend on time itself and declares no time
scale (the solvers cannot cap a held mass's steps then)."""

import warnings
import weakref

__all__ = ["TimeScaleWarning", "declares", "warn_without_time_scale"]


class TimeScaleWarning(UserWarning):
    """A force or system that may depend on time itself and declares no time scale.

    While a mass is held on the belt its motion has no error for the step control to
    see, so the steps grow long; a periodic or pulsed force can then pass the static
    limit and fall back inside one step, unseen. The solvers cap the steps at an eighth
    of a declared ``time_scale()``; without one they cannot. Warned once per class, when
    its first instance is made (``warnings.filterwarnings("ignore",
    category=models.TimeScaleWarning)`` silences it)."""


#: The classes warned about already (:class:`TimeScaleWarning` once per class).
_WARNED: weakref.WeakSet = weakref.WeakSet()


def declares(cls: type, base: type, *names: str) -> bool:
    """Whether a class between ``cls`` and ``base`` (excluded) defines one of ``names``."""
    below = cls.__mro__[: cls.__mro__.index(base)]
    return any(name in vars(k) for k in below for name in names)


def warn_without_time_scale(obj, base: type, fix: str) -> None:
    """:class:`TimeScaleWarning` for ``obj``'s class, once, with ``fix``, the way to
    declare that it does not depend on time itself."""
    cls = type(obj)
    if cls in _WARNED:
        return
    _WARNED.add(cls)
    warnings.warn(
        f"{cls.__name__} may depend on time itself and declares no time_scale(): a held "
        "mass's steps are then not capped, and a periodic or pulsed force can pass the "
        "static limit and fall back inside one step unseen. Declare time_scale() (the "
        "period [s]; return None where there is none, e.g. a ramp), or, when it depends "
        f"on t only through the state, {fix}.",
        TimeScaleWarning,
        stacklevel=4,
    )
