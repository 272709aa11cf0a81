"""The option objects of an experiment (``Protocol``) and of its numerics (``Numerics``,
``Regularisation``), and their resolution into the traced form the solvers take.

The public objects hold plain Python values and check them at construction. A sweep
*resolves* them once against a system and a dtype (:func:`resolve_protocol`,
:func:`resolve_numerics`): floats become arrays (traced: a new value never recompiles),
the few numbers that set array shapes or loop bounds stay static (``max_steps``, the
twin's components).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

__all__ = [
    "DEFAULT_ATOL",
    "DEFAULT_BAND",
    "DEFAULT_MAX_STEPS",
    "DEFAULT_RTOL",
    "MAX_STEPS_LIMIT",
    "Numerics",
    "Protocol",
    "Regularisation",
    "ResolvedNumerics",
    "ResolvedProtocol",
    "check_resolvable",
    "is_real_number",
    "positive_number",
    "resolve_dtype",
    "resolve_numerics",
    "resolve_protocol",
]

#: Default relative and absolute tolerances and smoothing band per dtype (float64
#: validated against the exact solution in ``tests/test_validation.py``; float32 against
#: float64 in ``tests/test_batch.py``).
DEFAULT_RTOL: dict[str, float] = {"float64": 1e-8, "float32": 1e-6}
DEFAULT_ATOL: dict[str, float] = {"float64": 1e-8, "float32": 1e-6}
DEFAULT_BAND: dict[str, float] = {"float64": 1e-5, "float32": 1e-3}
DEFAULT_MAX_STEPS: int = 200_000
#: The largest ``max_steps``: the step counts of a solve are ``int32`` (a larger budget
#: wrapped around in the queue of solves: ``2**31`` failed every point at its first
#: segment, ``2**32 + 100`` allowed 100 steps).
MAX_STEPS_LIMIT: int = 2**31 - 1


def is_real_number(value) -> bool:
    """Whether ``value`` is a real number: a Python or NumPy integer or float
    (``np.float32(0.5)`` included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def positive_number(name: str, value) -> float:
    """``value`` as a positive finite float, else a ``ValueError`` naming ``name``."""
    try:
        value = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`{name}` must be a positive number, got {value!r}.") from e
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"`{name}` must be positive and finite, got {value!r}.")
    return value


def check_resolvable(name: str, value: float, dtype) -> None:
    """A ``ValueError`` if the relative tolerance ``value`` lies below ``dtype``'s ``eps``:
    no step can meet it, and every solve would spend its whole step budget."""
    eps = float(np.finfo(dtype).eps)
    if value < eps:
        raise ValueError(
            f"`{name}` = {value!r} is below the resolution of {np.dtype(dtype).name} "
            f"({eps:.3g}): no step can meet it, and every solve would fail with "
            "max_steps_reached."
        )


def _fraction(name: str, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as e:
        raise ValueError(f"`{name}` must be a number in (0, 1), got {value!r}.") from e
    if not (math.isfinite(value) and 0 < value < 1):
        raise ValueError(f"`{name}` must lie strictly between 0 and 1, got {value!r}.")
    return value


def resolve_dtype(dtype) -> np.dtype:
    """``float64`` or ``float32``, else a ``ValueError``."""
    try:
        dt = np.dtype(dtype)
    except TypeError as e:
        raise ValueError(f"`dtype` must be 'float64' or 'float32', got {dtype!r}.") from e
    if dt not in (np.dtype(np.float64), np.dtype(np.float32)):
        raise ValueError(f"`dtype` must be 'float64' or 'float32', got {dtype!r}.")
    return dt


class Regularisation(eqx.Module):
    """Regularisation of the non-smooth friction law: smoothing band plus projection.

    The batch solver integrates a *regularised* system and converges to the exact
    non-smooth (Filippov) solution as ``band -> 0`` (see the README's convergence
    study):

    - **Smoothing.** ``sign(w)`` in the kinetic law is replaced by
      ``clip(w / band, -1, 1)``: exact for ``|w| >= band``, Lipschitz inside, so a mass
      that passes through ``w = 0`` (``|F_i| > F_s,i``) crosses a continuous field.
    - **Sticking projection.** After every accepted step, a slipping mass with
      ``|w_i| <= band`` (or whose ``w_i`` changed sign during the step) and
      ``|F_i| <= F_s,i`` is projected onto the sticking state: ``x_i' := v0`` and its
      stick flag is set. A stuck mass obeys the static law (zero acceleration while
      ``|F_i| <= F_s,i``, the break-away acceleration after); it is re-projected while
      ``|F_i| <= F_s,i`` and released once ``|w_i| > band``.

    **Fields:** ``band``, the half-width of the smoothing band in relative velocity
    [m/s]; default ``1e-5`` (``1e-3`` in float32). Errors scale roughly linearly with
    it; a smaller band costs more steps near stick-slip transitions. Traced: a new band
    does not recompile.
    """

    band: float = 1e-5

    def __check_init__(self):
        if not (isinstance(self.band, int | float) and math.isfinite(self.band)):
            raise ValueError(f"`band` must be a finite float, got {self.band!r}.")
        if not 0 < self.band < 1:
            raise ValueError(f"`band` must lie in (0, 1) [m/s], got {self.band!r}.")


class Protocol(eqx.Module):
    """The numerical experiment of the paper (Awrejcewicz, Dzyubak & Grebogi 2005, section 5).

    - ``t_end = 120`` s: the end of the simulation.
    - ``t_transient = 60`` s: the end of the transient, start of the analysis window.
    - ``alpha = 1/3``: the divergence threshold of eq. (6).
    - ``delta = 0.1``: the threshold of condition (5).
    - ``perturbation = 0.005``: the twin's initial offset relative to ``A_i``.
    - ``y0``: the initial state ``(x_1, x_1', ..., x_n, x_n')``; ``None`` (default) the
      system's own (``initial_state()``; the paper's ``(0.01, 0.5, 0.01, 0.5)``).
    - ``twin_components``: the state components shifted for the twin, names from
      ``("x1", "v1", "x2", "v2", ...)``; ``None`` (default) every position. Static (a
      different choice compiles anew).
    """

    t_end: float = 120.0
    t_transient: float = 60.0
    alpha: float = 1 / 3
    delta: float = 0.1
    perturbation: float = 0.005
    y0: tuple[float, ...] | None = None
    twin_components: tuple[str, ...] | None = None

    def __init__(
        self,
        *,
        t_end: float = 120.0,
        t_transient: float = 60.0,
        alpha: float = 1 / 3,
        delta: float = 0.1,
        perturbation: float = 0.005,
        y0=None,
        twin_components=None,
    ):
        self.t_end = positive_number("t_end", t_end)
        try:
            tt = float(t_transient)
        except (TypeError, ValueError) as e:
            raise ValueError(f"`t_transient` must be a number, got {t_transient!r}.") from e
        if not (math.isfinite(tt) and 0 < tt < self.t_end):
            raise ValueError(
                f"`t_transient` must lie inside (0, t_end) = (0, {self.t_end}), got "
                f"{t_transient!r}."
            )
        self.t_transient = tt
        self.alpha = _fraction("alpha", alpha)
        self.delta = _fraction("delta", delta)
        p = positive_number("perturbation", perturbation)
        if p > 0.1:
            raise ValueError(
                "`perturbation` (relative size of the twin's initial offset) must be small: "
                f"in (0, 0.1], got {perturbation!r}."
            )
        self.perturbation = p
        if y0 is not None:
            arr = np.asarray(y0, dtype=np.float64)
            if arr.ndim != 1 or arr.size % 2 or arr.size == 0 or not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"`y0` must be 2 n finite numbers (x_1, x_1', ..., x_n, x_n'), got {y0!r}."
                )
            y0 = tuple(float(v) for v in arr)
        self.y0 = y0
        if twin_components is not None:
            if isinstance(twin_components, str):
                twin_components = (twin_components,)
            try:
                comps = tuple(twin_components)
            except TypeError as e:
                raise ValueError(
                    f"`twin_components` must be state names like ('x1', 'x2'), got "
                    f"{twin_components!r}."
                ) from e
            if (
                not comps
                or not all(isinstance(c, str) for c in comps)
                or len(set(comps)) != len(comps)
            ):
                raise ValueError(
                    f"`twin_components` must be distinct state names like ('x1', 'x2'), got "
                    f"{twin_components!r}."
                )
            twin_components = comps
        self.twin_components = twin_components


class Numerics(eqx.Module):
    """How the ODEs are solved.

    - ``solver``: an explicit adaptive diffrax Runge-Kutta solver (default
      ``diffrax.Tsit5()``).
    - ``rtol``, ``atol``: tolerances of the PID step-size controller (default ``1e-8``
      in float64, ``1e-6`` in float32; an ``rtol`` below the dtype's ``eps`` is refused).
    - ``max_steps = 200_000``: the step budget of one solve (static; at most
      ``2**31 - 1``).
    - ``regularisation``: a :class:`Regularisation`, or its band as a float (default
      band ``1e-5`` m/s in float64, ``1e-3`` in float32).
    - ``escape_radius = 1e6``: a solve stops with status ``escaped`` once ``|q|``
      exceeds it.
    - ``dtype = "float64"`` or ``"float32"``: the computation runs under
      ``jax.enable_x64`` accordingly.
    """

    solver: diffrax.AbstractAdaptiveSolver
    rtol: float | None
    atol: float | None
    max_steps: int
    regularisation: Regularisation | None
    escape_radius: float
    dtype: str

    def __init__(
        self,
        *,
        solver=None,
        rtol=None,
        atol=None,
        max_steps: int = DEFAULT_MAX_STEPS,
        regularisation=None,
        escape_radius: float = 1e6,
        dtype="float64",
    ):
        solver = diffrax.Tsit5() if solver is None else solver
        if not isinstance(solver, diffrax.AbstractERK):
            raise ValueError(
                "`solver` must be an explicit adaptive Runge-Kutta solver of diffrax "
                f"(e.g. diffrax.Tsit5(), diffrax.Dopri5(), diffrax.Dopri8()), got {solver!r}."
            )
        self.solver = solver
        self.rtol = None if rtol is None else positive_number("rtol", rtol)
        self.atol = None if atol is None else positive_number("atol", atol)
        if not (isinstance(max_steps, int | np.integer) and not isinstance(max_steps, bool)):
            raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
        if max_steps <= 0:
            raise ValueError(f"`max_steps` must be a positive integer, got {max_steps!r}.")
        if max_steps > MAX_STEPS_LIMIT:
            raise ValueError(
                f"`max_steps` must be at most 2**31 - 1 = {MAX_STEPS_LIMIT} (a solve counts "
                f"its steps in 32-bit integers), got {max_steps!r}."
            )
        self.max_steps = int(max_steps)
        if is_real_number(regularisation):
            regularisation = Regularisation(band=float(regularisation))
        elif regularisation is not None and not isinstance(regularisation, Regularisation):
            raise ValueError(
                "`regularisation` must be a stickslip_jax.Regularisation or a band [m/s], got "
                f"{regularisation!r}."
            )
        self.regularisation = regularisation
        self.escape_radius = positive_number("escape_radius", escape_radius)
        self.dtype = resolve_dtype(dtype).name
        if self.rtol is not None:
            check_resolvable("rtol", self.rtol, self.dtype)

    def resolved_values(self) -> tuple[float, float, float]:
        """``(rtol, atol, band)`` with the dtype's defaults filled in."""
        rtol = DEFAULT_RTOL[self.dtype] if self.rtol is None else self.rtol
        atol = DEFAULT_ATOL[self.dtype] if self.atol is None else self.atol
        reg = self.regularisation
        band = DEFAULT_BAND[self.dtype] if reg is None else float(reg.band)
        return rtol, atol, band

    def config(self) -> dict[str, object]:
        """The numerics as JSON/netCDF-safe values."""
        rtol, atol, band = self.resolved_values()
        return {
            "solver": type(self.solver).__name__,
            "rtol": rtol,
            "atol": atol,
            "max_steps": self.max_steps,
            "step_size_controller": "PIDController(pcoeff=0, icoeff=1) on the RMS of the state",
            "regularisation_band": band,
            "escape_radius": self.escape_radius,
            "dtype": self.dtype,
        }


class ResolvedProtocol(eqx.Module):
    """A :class:`Protocol` for one system and dtype; the floats traced.

    ``twin_shift`` is ``(2 n,)``: for each state component the index of the oscillator
    whose amplitude scales its twin offset, or ``-1`` for components not shifted.
    """

    y0: Float[Array, " 2n"]
    t_end: Float[Array, ""]
    t_transient: Float[Array, ""]
    alpha: Float[Array, ""]
    delta: Float[Array, ""]
    perturbation: Float[Array, ""]
    twin_shift: tuple[int, ...] = eqx.field(static=True)


class ResolvedNumerics(eqx.Module):
    """A :class:`Numerics` for one dtype; tolerances and band traced.

    ``indicators`` are the resolved chaos indicators of the sweep.
    """

    solver: diffrax.AbstractAdaptiveSolver
    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    band: Float[Array, ""]
    escape_radius: Float[Array, ""]
    max_steps: int = eqx.field(static=True)
    indicators: tuple = ()


def twin_shift_of(components: Sequence[str] | None, state_names: Sequence[str]) -> tuple[int, ...]:
    """``ResolvedProtocol.twin_shift`` for the named components (default: positions)."""
    n = len(state_names) // 2
    if components is None:
        components = [state_names[2 * i] for i in range(n)]
    unknown = [c for c in components if c not in state_names]
    if unknown:
        raise ValueError(
            f"`twin_components` names {unknown}, not components of this system's state "
            f"{tuple(state_names)}."
        )
    chosen = {state_names.index(c) for c in components}
    return tuple(j // 2 if j in chosen else -1 for j in range(2 * n))


def resolve_protocol(protocol: Protocol, system, dtype: np.dtype) -> ResolvedProtocol:
    """``protocol`` for ``system`` (its initial state by default) in ``dtype``."""
    y0 = system.initial_state() if protocol.y0 is None else protocol.y0
    if len(y0) != 2 * system.n:
        raise ValueError(
            f"`y0` must have 2 n = {2 * system.n} entries for {type(system).__name__} "
            f"({', '.join(system.state_names())}), got {len(y0)}."
        )

    def arr(v):
        return jnp.asarray(v, dtype=dtype)

    return ResolvedProtocol(
        y0=arr(np.asarray(y0, np.float64)),
        t_end=arr(protocol.t_end),
        t_transient=arr(protocol.t_transient),
        alpha=arr(protocol.alpha),
        delta=arr(protocol.delta),
        perturbation=arr(protocol.perturbation),
        twin_shift=twin_shift_of(protocol.twin_components, system.state_names()),
    )


def resolve_numerics(numerics: Numerics, indicators: tuple = ()) -> ResolvedNumerics:
    """``numerics`` in its dtype, with the resolved ``indicators``."""
    dt = np.dtype(numerics.dtype)
    rtol, atol, band = numerics.resolved_values()
    return ResolvedNumerics(
        solver=numerics.solver,
        rtol=jnp.asarray(rtol, dt),
        atol=jnp.asarray(atol, dt),
        band=jnp.asarray(band, dt),
        escape_radius=jnp.asarray(numerics.escape_radius, dt),
        max_steps=numerics.max_steps,
        indicators=tuple(indicators),
    )


def protocol_config(protocol: ResolvedProtocol, state_names: Sequence[str]) -> dict[str, object]:
    """The resolved protocol as JSON/netCDF-safe values."""
    return {
        "y0": [float(v) for v in np.asarray(protocol.y0)],
        "t_end": float(protocol.t_end),
        "t_transient": float(protocol.t_transient),
        "alpha": float(protocol.alpha),
        "delta": float(protocol.delta),
        "perturbation": float(protocol.perturbation),
        "twin_components": ",".join(
            state_names[j] for j, k in enumerate(protocol.twin_shift) if k >= 0
        ),
    }
