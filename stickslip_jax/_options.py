"""Checking and packing the keyword options shared by the public functions."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import diffrax
import jax.numpy as jnp
import numpy as np

from ._grid import check_fraction, check_protocol
from ._indicators import STATE_COMPONENTS, Numerics, Protocol
from ._model import Regularisation

__all__ = [
    "DEFAULT_ATOL",
    "DEFAULT_BAND",
    "DEFAULT_MAX_STEPS",
    "DEFAULT_RTOL",
    "check_unknown",
    "make_numerics",
    "make_protocol",
    "numerics_config",
    "positive_number",
    "resolve_dtype",
]

#: Default relative and absolute tolerances and smoothing band per dtype (float64
#: validated against the exact solution in ``tests/test_validation.py``; float32 against
#: float64 in ``tests/test_batch.py``).
DEFAULT_RTOL: dict[str, float] = {"float64": 1e-8, "float32": 1e-6}
DEFAULT_ATOL: dict[str, float] = {"float64": 1e-8, "float32": 1e-6}
DEFAULT_BAND: dict[str, float] = {"float64": 1e-5, "float32": 1e-3}
DEFAULT_MAX_STEPS: int = 200_000


def check_unknown(function: str, unknown: Mapping[str, object], valid: Sequence[str]) -> None:
    """Raise a ``ValueError`` naming unknown keyword arguments."""
    if unknown:
        names = ", ".join(f"`{k}`" for k in sorted(unknown))
        raise ValueError(
            f"{function}() got unknown keyword argument(s) {names}. "
            f"Valid keyword arguments: {', '.join(valid)}."
        )


def resolve_dtype(dtype) -> np.dtype:
    """``float64`` or ``float32``."""
    try:
        dt = np.dtype(dtype)
    except TypeError as e:
        raise ValueError(f"`dtype` must be 'float64' or 'float32', got {dtype!r}.") from e
    if dt not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ValueError(f"`dtype` must be 'float64' or 'float32', got {dtype!r}.")
    return dt


def positive_number(name: str, value) -> float:
    """`value` as a positive finite float, else a ValueError naming `name`."""
    try:
        value = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`{name}` must be a positive number, got {value!r}.") from e
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be positive and finite, got {value!r}.")
    return value


def make_protocol(
    *,
    y0,
    t_end,
    t_transient,
    alpha,
    delta,
    perturbation,
    dtype: np.dtype,
) -> Protocol:
    y0_arr, t_end, t_transient = check_protocol(
        y0=y0, t_end=t_end, t_transient=t_transient, perturbation=perturbation
    )
    alpha = check_fraction("alpha", alpha)
    delta = check_fraction("delta", delta)

    def arr(v):
        return jnp.asarray(v, dtype=dtype)

    return Protocol(
        y0=arr(y0_arr),
        t_end=arr(t_end),
        t_transient=arr(t_transient),
        alpha=arr(alpha),
        delta=arr(delta),
        perturbation=arr(float(perturbation)),
    )


def _twin_indices(twin_components) -> tuple[int, ...]:
    if isinstance(twin_components, str):
        twin_components = (twin_components,)
    try:
        comps = tuple(twin_components)
    except TypeError as e:
        raise ValueError(
            f"`twin_components` must be names from {STATE_COMPONENTS}, got {twin_components!r}."
        ) from e
    if not comps or any(c not in STATE_COMPONENTS for c in comps) or len(set(comps)) != len(comps):
        raise ValueError(
            "`twin_components` must be distinct names from "
            f"{STATE_COMPONENTS}, got {twin_components!r}."
        )
    return tuple(sorted(STATE_COMPONENTS.index(c) for c in comps))


def make_numerics(
    *,
    solver,
    rtol,
    atol,
    max_steps,
    regularisation,
    escape_radius,
    twin_components=("x1", "x2"),
    dtype: np.dtype,
) -> Numerics:
    solver = diffrax.Tsit5() if solver is None else solver
    if not isinstance(solver, diffrax.AbstractERK):
        raise ValueError(
            "`solver` must be an explicit adaptive Runge-Kutta solver of diffrax "
            f"(e.g. diffrax.Tsit5(), diffrax.Dopri5(), diffrax.Dopri8()), got {solver!r}."
        )
    rtol = positive_number("rtol", DEFAULT_RTOL[dtype.name] if rtol is None else rtol)
    atol = positive_number("atol", DEFAULT_ATOL[dtype.name] if atol is None else atol)
    if not (isinstance(max_steps, int | np.integer) and not isinstance(max_steps, bool)):
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if max_steps <= 0:
        raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
    if regularisation is None:
        regularisation = Regularisation(band=DEFAULT_BAND[dtype.name])
    elif isinstance(regularisation, int | float) and not isinstance(regularisation, bool):
        regularisation = Regularisation(band=float(regularisation))
    elif not isinstance(regularisation, Regularisation):
        raise ValueError(
            f"`regularisation` must be a stickslip_jax.Regularisation, got {regularisation!r}."
        )
    escape_radius = positive_number("escape_radius", escape_radius)
    return Numerics(
        solver=solver,
        rtol=jnp.asarray(rtol, dtype=dtype),
        atol=jnp.asarray(atol, dtype=dtype),
        max_steps=int(max_steps),
        regularisation=regularisation,
        escape_radius=escape_radius,
        twin_components=_twin_indices(twin_components),
    )


def numerics_config(numerics: Numerics, dtype: np.dtype) -> dict[str, object]:
    """The solver configuration as JSON/netCDF-safe values."""
    return {
        "solver": type(numerics.solver).__name__,
        "rtol": float(numerics.rtol),
        "atol": float(numerics.atol),
        "max_steps": numerics.max_steps,
        "step_size_controller": "PIDController(pcoeff=0, icoeff=1) on RMS of (x1, x1', x2, x2')",
        "regularisation_band": float(numerics.regularisation.band),
        "escape_radius": float(numerics.escape_radius),
        "dtype": str(dtype),
    }
