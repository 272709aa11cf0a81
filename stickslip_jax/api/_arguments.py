"""The arguments of the public functions: the system, grid axes and option objects.

A call names the system first (or leaves it out: the paper's
:class:`~stickslip_jax.models.TwoMassBelt`), the parameter values (scalars or 1-D grid
axes) by name, and the options as typed objects (``protocol=Protocol(...)``,
``numerics=Numerics(...)``, ``execution=Execution(...)``) or, equivalently, as the flat
keywords of those objects (``t_end=80``, ``rtol=1e-9``, ``chunk_size=64``, as the
earlier releases took them). Giving both for one object, a name that is neither, or a
keyword that could mean a parameter and an option, is a ``ValueError`` that says so.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ..models import AbstractBeltSystem, TwoMassBelt
from ..models._checks import check_shapes
from ..models._parameters import check_parameter_values, is_concrete
from ..numerics import Numerics, Protocol, is_real_number
from ..sweep import Grid, make_grid, make_points

__all__ = [
    "Execution",
    "bind_parameters",
    "check_point_values",
    "grid_of",
    "split_arguments",
    "system_argument",
    "traced_checks",
]


class Execution(eqx.Module):
    """How a sweep is run (never what it computes).

    - ``chunk_size``: points per vmapped batch (the lanes of a queue of solves) and the
      chunks of a store (default: as many as fit ``memory_budget`` per device, at
      most 128 on a CPU, at most an equal share of the points per device rounded up
      to a power of two and at least 8 (if the budget allows), so that grids of
      similar sizes share their compilation). A given ``chunk_size`` is capped at the
      grid's number of points, or at 8 for a grid of fewer points: a grid of 2 points
      in chunks of 4 runs 4 lanes, and shares the compiled programs of larger grids in
      chunks of 4. A store being resumed keeps its own chunk size when none is given.
    - ``memory_budget = 2**30``: bytes per device for the default chunk size.
    - ``process_index``, ``process_count``, ``wait``: split a sweep between processes
      sharing a ``store`` (see :func:`~stickslip_jax.classify_grid`).
    - ``queue = True``: run each pass of ``classify_grid`` as a queue of solves per
      device: a lane takes the next point as soon as its solve is done instead of
      waiting for the slowest point of its chunk (``sweep.CLASSIFY_QUEUED``, one
      program over all devices). ``False``: chunks (``sweep.CLASSIFY``). The results
      are the same bit for bit; the queue took 0.71-0.89x the time of the chunks on the
      paper's section (benchmarks/RESULTS.md, sections R and S). A sweep whose
      indicators sample the twin solve at given times (the orbit test) uses chunks.
    """

    chunk_size: int | None = None
    memory_budget: float = 2**30
    process_index: int | None = None
    process_count: int | None = None
    wait: float | None = None
    queue: bool = True

    def __check_init__(self):
        cs = self.chunk_size
        if cs is not None and not (
            isinstance(cs, int | np.integer) and not isinstance(cs, bool) and cs > 0
        ):
            raise ValueError(f"`chunk_size` must be a positive integer, got {cs!r}.")
        mb = self.memory_budget
        if not (is_real_number(mb) and math.isfinite(mb) and mb > 0):
            raise ValueError(f"`memory_budget` must be a positive number of bytes, got {mb!r}.")
        if not isinstance(self.queue, bool):
            raise ValueError(f"`queue` must be True or False, got {self.queue!r}.")
        w = self.wait
        if w is not None and not (is_real_number(w) and w >= 0):
            raise ValueError(f"`wait` must be a non-negative number of seconds or None, got {w!r}.")


_OPTION_KEYS: dict[str, tuple[str, ...]] = {
    "protocol": (
        "t_end",
        "t_transient",
        "alpha",
        "delta",
        "perturbation",
        "y0",
        "twin_components",
    ),
    "numerics": (
        "solver",
        "rtol",
        "atol",
        "max_steps",
        "regularisation",
        "escape_radius",
        "dtype",
    ),
    "execution": (
        "chunk_size",
        "memory_budget",
        "process_index",
        "process_count",
        "wait",
        "queue",
    ),
}
_CLASSES = {"protocol": Protocol, "numerics": Numerics, "execution": Execution}


def system_argument(system, function: str, *, positional: bool = True) -> AbstractBeltSystem:
    """The system argument: ``None`` is the paper's; anything else must be a system
    whose methods return the shapes the solvers expect (:func:`models._checks.check_shapes`).
    ``positional``: whether ``function`` takes it first and positionally (for the
    message)."""
    if system is None:
        return TwoMassBelt()
    if not isinstance(system, AbstractBeltSystem):
        where = "the first positional argument" if positional else "`system`"
        raise TypeError(
            f"{function}(): {where} is the system, a "
            f"stickslip_jax.models.AbstractBeltSystem (e.g. models.TwoMassBelt()), got "
            f"{system!r}. Give parameter values by name, e.g. {function}(v0=[1.0, 2.0])."
        )
    check_shapes(system)
    return system


def split_arguments(
    function: str,
    system: AbstractBeltSystem,
    keywords: Mapping[str, object],
    objects: Mapping[str, object],
    groups: tuple[str, ...] = ("protocol", "numerics", "execution"),
    protocol_defaults: Mapping[str, object] | None = None,
) -> tuple[dict[str, object], dict[str, eqx.Module]]:
    """Split a call's ``**keywords`` into parameter values and option objects.

    ``objects``: the option objects given explicitly (``None`` when not). Returns
    ``(parameters, options)``: the parameter values by name, and one option object per
    group of ``groups``, built from its flat keywords when it was not given.
    ``protocol_defaults`` overrides the defaults of flat protocol keywords.
    """
    names = system.parameters()
    parameters: dict[str, object] = {}
    flat: dict[str, dict[str, object]] = {g: {} for g in groups}
    unknown = []
    for key, value in keywords.items():
        group = next((g for g in groups if key in _OPTION_KEYS[g]), None)
        if key in names:
            if group is not None and objects.get(group) is None:
                raise ValueError(
                    f"{function}(): `{key}` names both the parameter `{key}` of "
                    f"{type(system).__name__} ({names[key].long_name}) and the {group} "
                    f"option `{key}`. To sweep or set the parameter, pass the {group} "
                    f"options as `{group}={_CLASSES[group].__name__}(...)`; then `{key}=` "
                    "is the parameter."
                )
            parameters[key] = value
        elif group is not None:
            flat[group][key] = value
        else:
            unknown.append(key)
    if unknown:
        options = [k for g in groups for k in _OPTION_KEYS[g]]
        raise ValueError(
            f"{function}() got unknown keyword argument(s) {', '.join(map(repr, unknown))}. "
            f"Parameters of {type(system).__name__}: {', '.join(names)}; options: "
            f"{', '.join(options)} (or {', '.join(f'{g}=' for g in groups)})."
        )
    options: dict[str, eqx.Module] = {}
    for group in groups:
        given = objects.get(group)
        if given is not None:
            if flat[group]:
                raise ValueError(
                    f"{function}(): give the {group} options either as `{group}=` or as "
                    f"keywords ({', '.join(flat[group])}), not both."
                )
            if not isinstance(given, _CLASSES[group]):
                raise TypeError(
                    f"`{group}` must be a stickslip_jax.{_CLASSES[group].__name__}, got {given!r}."
                )
            options[group] = given
        else:
            kw = flat[group]
            if group == "protocol" and protocol_defaults:
                kw = {**protocol_defaults, **kw}
            options[group] = _CLASSES[group](**kw)
    return parameters, options


def bind_parameters(
    function: str, system: AbstractBeltSystem, positional: tuple, keywords: dict
) -> dict[str, object]:
    """Positional values bound to the system's parameters in order, plus keywords."""
    names = list(system.parameters())
    if len(positional) > len(names):
        raise TypeError(
            f"{function}() takes at most {len(names)} positional parameters "
            f"({', '.join(names)}), got {len(positional)}."
        )
    values = dict(zip(names, positional, strict=False))
    for k, v in keywords.items():
        if k not in names:
            raise ValueError(
                f"{function}() got an unknown argument `{k}`; the parameters of "
                f"{type(system).__name__} are {', '.join(names)}."
            )
        if k in values:
            raise TypeError(f"{function}() got `{k}` both by position and by name.")
        values[k] = v
    return values


def grid_of(system: AbstractBeltSystem, values: Mapping[str, object], layout) -> Grid:
    """The parameter values of a call as a grid (``layout="grid"``: every 1-D array an
    axis, crossed; :func:`~stickslip_jax.sweep.make_grid`) or as points
    (``layout="points"``: the 1-D arrays of one length zipped, the single axis
    ``point``; :func:`~stickslip_jax.sweep.make_points`)."""
    if isinstance(layout, str) and layout == "grid":
        return make_grid(system, values)
    if isinstance(layout, str) and layout == "points":
        return make_points(system, values)
    raise ValueError(
        "`layout` must be 'grid' (the 1-D arrays are axes, crossed) or 'points' (they "
        f"are zipped: point k takes the k-th value of each), got {layout!r}."
    )


def check_point_values(system: AbstractBeltSystem, values: dict) -> None:
    """Concrete values: shapes and bounds now; traced ones are checked in the graph."""
    concrete = {}
    for name, value in values.items():
        if not is_concrete(value):
            continue
        arr = np.asarray(value)
        if arr.shape != ():
            raise ValueError(
                f"`{name}` must be a scalar (use jax.vmap for a batch), got shape {arr.shape}."
            )
        if not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
            raise ValueError(f"`{name}` must be a real number, got {value!r}.")
        concrete[name] = arr
    check_parameter_values(system, concrete)


def traced_checks(system: AbstractBeltSystem, values: dict, dtype) -> dict:
    """``values`` as arrays, with an ``eqx.error_if`` on the bounds of traced ones."""
    params = system.parameters()
    out = {}
    for name, value in values.items():
        arr = jnp.asarray(value, dtype=dtype)
        if not is_concrete(value):
            info = params[name].info
            lo = (arr <= info.lower) if info.lower_open else (arr < info.lower)
            hi = (arr >= info.upper) if info.upper_open else (arr > info.upper)
            arr = eqx.error_if(
                arr,
                lo | hi | ~jnp.isfinite(arr),
                f"amplitudes: `{name}` must be finite and lie in {info.bounds_text()}.",
            )
        out[name] = arr
    for name, p in params.items():  # `static <= ...`-type relations of traced values
        traced = [k for k in (name, p.at_most) if k in values and not is_concrete(values[k])]
        if p.at_most is None or not traced:
            continue
        lo, hi = (
            out[k] if k in out else jnp.asarray(params[k].where(system), dtype)
            for k in (name, p.at_most)
        )
        out[traced[0]] = eqx.error_if(
            out[traced[0]], lo > hi, f"amplitudes: `{name}` must not exceed `{p.at_most}`."
        )
    return out
