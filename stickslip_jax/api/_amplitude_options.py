"""The options of an amplitude solve (``amplitudes``, ``sensitivity_map``): defaults and
checks, in plain Python before anything is traced."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..numerics import check_resolvable, positive_number

__all__ = [
    "DEFAULT_DT_SAMPLE",
    "DEFAULT_GRAD_MAX_STEPS",
    "DEFAULT_GRAD_TOL",
    "DEFAULT_SMOOTHING",
    "NEWTON_ATOL",
    "NEWTON_RTOL",
    "TOL_PER_SMOOTHING",
    "AmplitudeConfig",
    "default_tolerance",
    "make_config",
]

#: Default half-width ``eps`` [m/s] of the ``tanh`` friction smoothing.
DEFAULT_SMOOTHING: float = 1e-5
#: Default relative/absolute tolerance of the implicit solve (float64) at the default
#: smoothing; a narrower smoothing ``eps`` gets ``TOL_PER_SMOOTHING * eps`` (see
#: :func:`default_tolerance`).
DEFAULT_GRAD_TOL: float = 1e-10
#: The default tolerance per unit of smoothing width [s/m]: ``1e-10`` at ``eps = 1e-5``.
TOL_PER_SMOOTHING: float = 1e-5
#: Default sampling step [s] of the analysis window.
DEFAULT_DT_SAMPLE: float = 0.01
#: Default maximum number of solver steps.
DEFAULT_GRAD_MAX_STEPS: int = 400_000

NEWTON_RTOL = 1e-3
NEWTON_ATOL = 1e-6
_ADJOINTS = ("reverse", "forward")
_MEASURES = ("max", "softmax")


class AmplitudeConfig(eqx.Module):
    """The validated configuration of one amplitude solve (:func:`make_config`).

    What fixes the compiled program's shape or structure is static (``n_samples``,
    ``max_steps``, ``adjoint``, ``measure``); the numbers (``t_end``, ``t_transient``,
    ``smoothing``, ``rtol``, ``atol``, ``softness``) are leaves, Python floats as made and
    arrays after :meth:`traced`, so that another time window (of the same number of
    samples), smoothing or tolerance compiles nothing new.
    """

    t_end: float
    t_transient: float
    n_samples: int = eqx.field(static=True)
    smoothing: float
    rtol: float
    atol: float
    max_steps: int = eqx.field(static=True)
    adjoint: str = eqx.field(static=True)
    measure: str = eqx.field(static=True)
    softness: float

    def traced(self, dtype) -> AmplitudeConfig:
        """This configuration with its numbers as arrays of ``dtype`` (a jitted
        function's Python floats are static: each value would compile anew)."""
        return AmplitudeConfig(
            t_end=jnp.asarray(self.t_end, dtype),
            t_transient=jnp.asarray(self.t_transient, dtype),
            n_samples=self.n_samples,
            smoothing=jnp.asarray(self.smoothing, dtype),
            rtol=jnp.asarray(self.rtol, dtype),
            atol=jnp.asarray(self.atol, dtype),
            max_steps=self.max_steps,
            adjoint=self.adjoint,
            measure=self.measure,
            softness=jnp.asarray(self.softness, dtype),
        )


def default_tolerance(smoothing: float) -> float:
    """``rtol = atol`` used when none is given: ``min(1e-10, 1e-5 s/m * eps)``.

    The sensitivities through the sticking layer need the tolerance to shrink with its
    width: on a 3-block chain (``InverseVelocity(1, 1)``, ``v0 = 1.2``) ``eps = 1e-6`` at
    ``1e-10`` gave ``dA_1/dv0`` 77 % off (0.6 % at ``1e-11``), with the amplitude right.
    """
    return min(DEFAULT_GRAD_TOL, float(f"{TOL_PER_SMOOTHING * smoothing:.12g}"))


def make_config(
    *,
    t_end,
    t_transient,
    dt_sample,
    smoothing,
    rtol,
    atol,
    max_steps,
    adjoint,
    measure,
    softness,
) -> AmplitudeConfig:
    """Check the options of an amplitude solve (plain Python, before tracing)."""
    t_end = positive_number("t_end", t_end)
    try:
        t_transient = float(t_transient)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`t_transient` must be a number, got {t_transient!r}.") from e
    if not (math.isfinite(t_transient) and 0 <= t_transient < t_end):
        raise ValueError(
            f"need 0 <= t_transient < t_end, got t_transient={t_transient!r}, t_end={t_end!r}."
        )
    dt_sample = positive_number("dt_sample", dt_sample)
    n = round((t_end - t_transient) / dt_sample)
    if n < 2:
        raise ValueError(
            f"`dt_sample` = {dt_sample} leaves fewer than 3 samples in the window "
            f"[{t_transient}, {t_end}]."
        )
    smoothing = positive_number("smoothing", smoothing)
    if smoothing >= 1:
        raise ValueError(f"`smoothing` must lie in (0, 1) [m/s], got {smoothing!r}.")
    rtol = positive_number("rtol", default_tolerance(smoothing) if rtol is None else rtol)
    atol = positive_number("atol", default_tolerance(smoothing) if atol is None else atol)
    check_resolvable("rtol", rtol, np.float64)
    if not (isinstance(max_steps, int | np.integer) and not isinstance(max_steps, bool)):
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if max_steps <= 0:
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if adjoint not in _ADJOINTS:
        raise ValueError(f"`adjoint` must be one of {_ADJOINTS}, got {adjoint!r}.")
    if measure not in _MEASURES:
        raise ValueError(f"`measure` must be one of {_MEASURES}, got {measure!r}.")
    softness = positive_number("softness", softness)
    return AmplitudeConfig(
        t_end=t_end,
        t_transient=t_transient,
        n_samples=int(n) + 1,
        smoothing=smoothing,
        rtol=rtol,
        atol=atol,
        max_steps=int(max_steps),
        adjoint=adjoint,
        measure=measure,
        softness=softness,
    )
