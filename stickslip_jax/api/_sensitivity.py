"""``sensitivity_map``: derivatives ``dA_i/dp`` of the amplitudes over a grid."""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from ..indicators import CORE_VARIABLES, TwinTest
from ..io import global_attrs, grid_metadata, parameter_coords
from ..models import AbstractBeltSystem, with_parameters
from ..numerics import Protocol, step_checks
from ..sweep import (
    MIN_CHUNK_POINTS,
    chunk_values,
    default_max_chunk_points,
    iter_chunks,
    template_of,
)
from ._amplitude_options import (
    DEFAULT_DT_SAMPLE,
    DEFAULT_GRAD_MAX_STEPS,
    DEFAULT_SMOOTHING,
    make_config,
)
from ._amplitudes import amplitudes_and_status
from ._arguments import bind_parameters, grid_of, system_argument
from ._classification_check import check_classification
from ._classify import PAPER_SECTION_T02, classify_grid, paper_axis
from ._points import classify_points

__all__ = ["sensitivity_map"]


def _derivative_units(units: str) -> str:
    return {
        "m s-1": "s",
        "N": "m N-1",
        "kg": "m kg-1",
        "N m-1": "m2 N-1",
        "1": "m",
    }.get(units, f"m ({units})-1")


def _batch_points(n_points: int) -> int:
    """Points of one batch of the map: ``n_points`` rounded up to a power of two, at
    least ``MIN_CHUNK_POINTS`` and at most ``default_max_chunk_points()``, as
    ``classify_grid``'s default chunks: the compiled kernel's shape follows the batch,
    so grids of similar sizes share one compilation."""
    pow2 = 1 << max(int(n_points) - 1, 0).bit_length()
    return int(min(max(MIN_CHUNK_POINTS, pow2), default_max_chunk_points()))


@eqx.filter_jit
def _map_kernel(values: dict, template, y0, cfg, wrt: tuple[str, ...]):
    """vmap over points of (A, dA/dp for p in wrt, status code), forward mode."""

    def one(point):
        def amp_of(sub):
            system = with_parameters(template, {**point, **dict(zip(wrt, sub, strict=True))})
            amp, code = amplitudes_and_status(system, y0, cfg, throw=False)
            return amp, (amp, code)

        sub = tuple(point[name] for name in wrt)
        jac, (amp, code) = jax.jacfwd(amp_of, has_aux=True)(sub)
        return amp, jnp.stack(jac, axis=-1), code

    return jax.vmap(one)(values)


def sensitivity_map(
    *values,
    system: AbstractBeltSystem | None = None,
    wrt: str | Sequence[str] = ("v0",),
    layout: str = "grid",
    y0=None,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    dt_sample: float = DEFAULT_DT_SAMPLE,
    smoothing: float = DEFAULT_SMOOTHING,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = DEFAULT_GRAD_MAX_STEPS,
    classification: xr.Dataset | None = None,
    classify_options: dict | None = None,
    **parameters,
) -> xr.Dataset:
    r"""Sensitivities ``dA_i/dp`` of the amplitudes over a parameter grid, as a Dataset.

    For every grid point, the amplitudes of :func:`~stickslip_jax.amplitudes` and their
    derivatives with respect to the parameters ``wrt`` (forward mode,
    ``jax.vmap(jax.jacfwd(...))`` with ``diffrax.ForwardMode``), in float64. Chaotic
    points (by the paper's twin test of :func:`~stickslip_jax.classify_grid`, computed
    on the same grid unless ``classification`` is given) have no meaningful derivative:
    their derivatives are NaN, and ``chaotic`` says why; a failed solve (``status`` or
    ``classification_status`` not ``ok``) gives NaN too. The amplitudes are kept at
    chaotic points.

    **Arguments:** parameter values as in :func:`~stickslip_jax.amplitudes`
    (positional in the system's parameter order, e.g. ``v0, T01, T02`` for the paper's
    system, or by name; scalars or 1-D arrays, every 1-D array a dimension named after
    it; the others keep the system's values; the paper's system with no values at all
    takes its section ``T02 = 19.62``). ``system``: default the paper's. ``wrt``: a name
    or names of the system's parameters (default ``("v0",)``). ``layout="points"``: the
    1-D arrays are zipped into points instead (one length ``N``, point ``k`` the
    ``k``-th value of each, as in :func:`~stickslip_jax.classify_points`, and with no
    values at all the system's one point; the classification is then
    ``classify_points``'s). Protocol and numerics as in
    :func:`~stickslip_jax.amplitudes`. ``classification``: a Dataset of
    ``classify_grid`` (``classify_points`` for points) of the same system on the same
    grid (the same points in the same order), with the same ``y0``,
    ``t_end`` and ``t_transient`` (its ``chaotic`` and ``status`` are used; the
    oscillators, swept axes, fixed parameters and, where its attributes give them, the
    system's class and the protocol are checked, a ``ValueError`` naming a mismatch);
    ``classify_options``: further keyword arguments for the ``classify_grid`` call
    otherwise.

    The points are computed in batches of a power of two points (at least
    ``MIN_CHUNK_POINTS``, at most ``default_max_chunk_points()``, as the chunks of
    ``classify_grid``), the last one padded by repeating its final point, so that grids
    of similar sizes share one compilation; a point's values do not depend on its batch.

    **Returns** an ``xarray.Dataset`` with dims named after the swept parameters (for
    points: ``point``, each varied parameter a coordinate along it) and
    ``oscillator = 1..n``: ``amplitude`` [m] (smoothed model), one
    ``d_amplitude_d_<p>`` per ``wrt`` entry (units ``m`` per unit of ``p``), the
    classification's ``chaotic`` (0/1), ``status`` (of the smoothed solve) and
    ``classification_status``, both with the flags of ``STATUS_MEANINGS``; every variable
    has ``long_name`` and ``units``. Plot e.g. with
    ``ds.d_amplitude_d_v0.sel(oscillator=1).plot(x="v0", y="T01")``.
    """
    explicit = system is not None
    system = system_argument(system, "sensitivity_map", positional=False)
    names = system.parameters()
    wrt_t = (wrt,) if isinstance(wrt, str) else tuple(wrt) if isinstance(wrt, Sequence) else ()
    if not wrt_t or any(w not in names for w in wrt_t) or len(set(wrt_t)) != len(wrt_t):
        raise ValueError(
            f"`wrt` must be distinct parameter names of {type(system).__name__} "
            f"({', '.join(names)}), got {wrt!r}."
        )
    bound = bind_parameters("sensitivity_map", system, values, parameters)
    bound = {k: v for k, v in bound.items() if v is not None}
    if not explicit and not bound and layout == "grid":
        bound = {"v0": paper_axis("v0"), "T01": paper_axis("T01"), "T02": PAPER_SECTION_T02}
    grid = grid_of(system, bound, layout)
    cfg = make_config(
        t_end=t_end,
        t_transient=t_transient,
        dt_sample=dt_sample,
        smoothing=smoothing,
        rtol=rtol,
        atol=atol,
        max_steps=max_steps,
        adjoint="forward",
        measure="max",
        softness=1e-3,
    )
    y0 = system.initial_state() if y0 is None else y0
    y0_np = np.asarray(y0, dtype=np.float64)
    if y0_np.shape != (2 * system.n,) or not np.all(np.isfinite(y0_np)):
        raise ValueError(f"`y0` must be {2 * system.n} finite numbers, got {y0!r}.")
    if classification is None:
        options = dict(classify_options or {})
        # The protocol as an object, so that parameters named like protocol options
        # (e.g. an inverse-velocity law's ``delta``) are parameters.
        protocol_keys = ("alpha", "delta", "perturbation", "twin_components")
        protocol = Protocol(
            y0=tuple(float(v) for v in y0_np),
            t_end=cfg.t_end,
            t_transient=cfg.t_transient,
            **{k: options.pop(k) for k in protocol_keys if k in options},
        )
        if grid.varied is None:
            given = {**grid.axes, **grid.scalars}
            classification = classify_grid(system, **given, protocol=protocol, **options)
        else:
            given = {**{k: grid.points[k] for k in grid.varied}, **grid.scalars}
            classification = classify_points(system, **given, protocol=protocol, **options)
    elif classify_options:
        raise ValueError("give either `classification` or `classify_options`, not both.")
    check_classification(classification, grid, system, cfg, y0_np)

    n = system.n
    size = _batch_points(grid.size)
    pieces = []
    with jax.enable_x64(True):
        template, y0_j = template_of(system), jnp.asarray(y0_np, jnp.float64)
        for start, stop in iter_chunks(grid.size, size):
            # Padded by repeating the last point: every batch has one shape, and a lane's
            # result does not depend on the others'.
            values = chunk_values(grid.points, start, stop, size, jnp.float64)
            out = _map_kernel(values, template, y0_j, cfg.traced(jnp.float64), wrt_t)
            pieces.append([np.asarray(a)[: stop - start] for a in out])
    amp, jac, code = (np.concatenate(p) for p in zip(*pieces, strict=True))

    dims = tuple(grid.axes)
    shape = grid.shape
    along = None if grid.varied is None else {k: grid.points[k] for k in grid.varied}
    chaotic = np.asarray(classification["chaotic"].transpose(*dims, "oscillator").values)
    cstatus = np.asarray(classification["status"].transpose(*dims).values)
    chaotic_pt = np.any(chaotic.reshape(-1, n) > 0, axis=-1)
    valid = (code == 0) & ~chaotic_pt & (cstatus.reshape(-1) == 0)
    jac = np.where(valid[:, None, None], jac, np.nan)

    data_vars = {
        "amplitude": xr.Variable(
            (*dims, "oscillator"),
            amp.reshape(*shape, n),
            {
                "long_name": "characteristic vibration amplitude A_i = (max x_i - min x_i) / 2 "
                "(tanh-smoothed friction)",
                "units": "m",
            },
        )
    }
    for j, name in enumerate(wrt_t):
        data_vars[f"d_amplitude_d_{name}"] = xr.Variable(
            (*dims, "oscillator"),
            jac[:, :, j].reshape(*shape, n),
            {
                "long_name": f"sensitivity dA_i/d{name} of the amplitude to the "
                f"{names[name].long_name} (NaN at chaotic or failed points)",
                "units": _derivative_units(names[name].units),
            },
        )
    chaotic_attrs = next(v.attrs for v in TwinTest().variables() if v.name == "chaotic")
    data_vars["chaotic"] = xr.Variable(
        (*dims, "oscillator"), chaotic.astype(np.int8), chaotic_attrs
    )
    status_attrs = next(v.attrs for v in CORE_VARIABLES if v.name == "status")
    data_vars["status"] = xr.Variable(
        dims,
        code.astype(np.int8).reshape(shape),
        {**status_attrs, "long_name": "solver status of the smoothed amplitude solve"},
    )
    data_vars["classification_status"] = xr.Variable(
        dims,
        cstatus.astype(np.int8),
        {**status_attrs, "long_name": "solver status of the classification"},
    )
    config = {
        "system": type(system).__name__,
        "n_oscillators": int(n),
        **{f"param_{k}": v for k, v in grid.scalars.items()},
        "swept": ",".join(grid.axes if grid.varied is None else grid.varied) or "none",
        "layout": layout,
        "wrt": ",".join(wrt_t),
        "y0": [float(v) for v in y0_np],
        "t_end": cfg.t_end,
        "t_transient": cfg.t_transient,
        "dt_sample": (cfg.t_end - cfg.t_transient) / (cfg.n_samples - 1),
        "smoothing": cfg.smoothing,
        "rtol": cfg.rtol,
        "atol": cfg.atol,
        "max_steps": cfg.max_steps,
        "solver": "Kvaerno5 (optimistix.Newton root finder)",
        "adjoint": "ForwardMode (jax.jacfwd)",
        "friction_law": "each law with sign(w) -> tanh(w / smoothing), static plateau",
        # The smooth solve has no projection: of the step checks only the step limit.
        **{k: v for k, v in step_checks(system).items() if k == "step_limit"},
    }
    return xr.Dataset(
        data_vars,
        coords=parameter_coords(grid.axes, grid.scalars, grid_metadata(grid), n, along=along),
        attrs=global_attrs("stickslip_jax sensitivity_map", config),
    )
