"""``classify_grid``: the paper's classification over a parameter grid, as a Dataset."""

from __future__ import annotations

import dataclasses
from typing import Any

import equinox as eqx
import jax
import numpy as np
import xarray as xr

from .._setup import keep_memory_maps
from ..indicators import CORE_VARIABLES, indicators_config, resolve_indicators
from ..io import (
    build_dataset,
    grid_metadata,
    resume_chunk_size,
    run_with_store,
    store_config,
    variable_to_json,
)
from ..models import AbstractBeltSystem
from ..numerics import (
    Numerics,
    Protocol,
    protocol_config,
    resolve_numerics,
    resolve_protocol,
    step_checks,
)
from ..sweep import (
    BYTES_PER_POINT,
    Progress,
    Sweep,
    chunk_size_for,
    classify_batch,
    make_grid,
    run_chunks,
    template_of,
)
from ._arguments import Execution, split_arguments, system_argument

__all__ = [
    "PAPER_SECTION_T01",
    "PAPER_SECTION_T02",
    "PreparedClassification",
    "check_store_arguments",
    "classification_outputs",
    "classify_grid",
    "paper_axis",
    "prepare_classification",
    "system_config",
    "system_structure",
]

#: The paper's two sections (Figures 3-6).
PAPER_SECTION_T02: float = 19.62
PAPER_SECTION_T01: float = 29.43


def paper_axis(name: str) -> np.ndarray:
    """The grid of a swept parameter of the paper's section when none is given.

    The paper samples with ``dv0 = 0.1`` and ``dT0i = 1`` but gives no ranges; we use
    ``v0 = 0.1 .. 4.0`` (the paper's named points lie in 0.9 .. 3.4) and
    ``T0i = 0 .. 50`` (they lie in 0.5 .. 41).
    """
    if name == "v0":
        return np.round(np.arange(1, 41) * 0.1, 10)
    if name in ("T01", "T02"):
        return np.arange(0.0, 51.0)
    raise ValueError(f"no paper axis for {name!r}")


def system_structure(system: AbstractBeltSystem) -> dict:
    """The structure of ``system`` (class, ``n``, its template and fixed data) as
    JSON-safe data: what a store checks besides the parameter values."""
    template = template_of(system)
    data = [
        np.asarray(leaf, np.float64).tolist()
        for leaf in jax.tree_util.tree_leaves(template)
        if isinstance(leaf, np.ndarray | jax.Array)
    ]
    return {
        "class": f"{type(system).__module__}.{type(system).__qualname__}",
        "n": int(system.n),
        "template": eqx.tree_pformat(template),  # the fields (a repr shows the arguments)
        "data": data,
    }


def system_config(system: AbstractBeltSystem) -> dict:
    """The system's entries of a Dataset's configuration: its class and ``n``, its
    structure as a string (``system_template``: the laws, forces and static fields, every
    parameter shown as 0.0; the values are the coordinates and ``param_*``) and, in
    ``config_json`` only, :func:`system_structure` (fixed arrays included)."""
    structure = system_structure(system)
    return {
        "system": type(system).__name__,
        "n_oscillators": int(system.n),
        "system_template": " ".join(structure["template"].split()),  # one line
        "system_structure": structure,
    }


@dataclasses.dataclass(frozen=True)
class PreparedClassification:
    """What a classification compiles and runs, resolved for one system and point count:
    the protocol, the indicators, the chunk size, the :class:`~stickslip_jax.sweep.Sweep`,
    the Dataset's variables and the configuration entries of the numerics."""

    protocol: Any
    indicators: tuple
    chunk_size: int
    sweep: Sweep
    variables: list
    config: dict


def prepare_classification(
    system: AbstractBeltSystem, n_points: int, prot, num, exe, indicators, *, store=None
) -> PreparedClassification:
    """Resolve a classification of ``n_points`` points of ``system`` (under
    ``jax.enable_x64`` as the dtype asks): :func:`classify_grid` and
    :func:`~stickslip_jax.classify_points` share it. A store resumes with its own chunk
    size unless ``exe.chunk_size`` is given."""
    dt = np.dtype(num.dtype)
    keep_memory_maps()  # before compiling: far enough from the process's limit
    rprot = resolve_protocol(prot, system, dt)
    resolved = resolve_indicators(
        indicators,
        t_transient=prot.t_transient,
        t_end=prot.t_end,
        dtype=dt,
        reserved=[v.name for v in CORE_VARIABLES],
    )
    rnum = resolve_numerics(num, resolved)
    per_point = int(BYTES_PER_POINT * max(1.0, system.n / 2))
    size = chunk_size_for(n_points, exe.chunk_size, exe.memory_budget, per_point)
    if store is not None and exe.chunk_size is None:  # a store resumes with its own
        size = resume_chunk_size(store, size)
    sweep = Sweep(
        classify_batch(rprot, rnum, queue=exe.queue),
        (template_of(system), rprot, rnum),
        size,
        dt,
    )
    variables = [*CORE_VARIABLES, *(v for ind in resolved for v in ind.variables())]
    config = {
        **protocol_config(rprot, system.state_names()),
        "chunk_size": size,
        **num.config(),
        **step_checks(system),
        **indicators_config(resolved),
    }
    return PreparedClassification(rprot, resolved, size, sweep, variables, config)


def check_store_arguments(exe, store, client) -> None:
    """The process split and the Dask client need a store (plain Python, before any
    work)."""
    if store is None and any(
        v is not None for v in (exe.process_index, exe.process_count, exe.wait)
    ):
        raise ValueError(
            "`process_index`, `process_count` and `wait` split a sweep between "
            "processes through a store; give `store=` as well."
        )
    if client is not None and store is None:
        raise ValueError(
            "`client` runs the chunks on a Dask cluster whose workers write them into a "
            "Zarr store: give store='....zarr' as well."
        )


def classification_outputs(
    prepared: PreparedClassification,
    system: AbstractBeltSystem,
    grid,
    num,
    exe,
    config: dict,
    function: str,
    store,
    client,
    bar,
) -> dict:
    """The flat outputs of a prepared classification over ``grid`` (a grid or points,
    :mod:`stickslip_jax.sweep`): computed in this process, or through ``store``
    (resumed, split between processes, or run by ``client``'s Dask workers), whose
    configuration names ``function`` and holds ``config``, the Dataset's attributes."""
    if store is None:
        return run_chunks(prepared.sweep, grid.points, on_chunk=bar)
    numerics = {**num.config(), **step_checks(system), "solver_repr": repr(num.solver)}
    return run_with_store(
        prepared.sweep,
        grid,
        store_config(
            function=function,
            system=system_structure(system),
            grid=grid,
            protocol=protocol_config(prepared.protocol, system.state_names()),
            numerics=numerics,
            indicators=indicators_config(prepared.indicators),
            chunk_size=prepared.chunk_size,
            dataset={
                "title": f"stickslip_jax {function}",
                "parameters": grid_metadata(grid),
                "variables": [variable_to_json(v) for v in prepared.variables],
                "attrs": config,
            },
        ),
        store,
        on_chunk=bar,
        process_index=exe.process_index,
        process_count=exe.process_count,
        wait=exe.wait,
        client=client,
    )


def classify_grid(
    system: AbstractBeltSystem | None = None,
    /,
    *,
    protocol: Protocol | None = None,
    numerics: Numerics | None = None,
    execution: Execution | None = None,
    indicators=("twin",),
    progress: bool = False,
    store=None,
    client=None,
    **parameters,
) -> xr.Dataset:
    r"""Classify chaotic/regular and stick-slip/slip-slip motion over a parameter grid.

    The method of Awrejcewicz, Dzyubak & Grebogi (2005), sections 3-5, for any
    belt-driven friction system (default the paper's
    :class:`~stickslip_jax.models.TwoMassBelt`, eq. (1)). For every grid point:

    - the nominal trajectory from ``y0`` over ``[0, t_end]``; over the analysis window
      ``[t_transient, t_end]`` the characteristic amplitudes
      :math:`A_i = (\max x_i - \min x_i)/2`;
    - a twin trajectory whose ``twin_components`` (default every position) start
      shifted by ``perturbation * A_i``; the divergence
      :math:`D_i = \max_{t \in \mathrm{window}} |x_i - \tilde x_i| / A_i`; oscillator
      ``i`` is *chaotic* when :math:`D_i > \alpha` (eq. (6)), the point
      *hyper-chaotic* when at least two oscillators are;
    - the stick intervals (:math:`\dot x_i = v_0`, eq. (4)) inside the window: the
      longest :math:`\max \Delta t_{st,i}`, their number and the stuck fraction; the
      paper's classes (none, < 0.5, 0.5..2, 2..5, > 5 s) and condition (5)
      :math:`|v_0| \max \Delta t_{st,i} > \delta A_i`.

    The grid is solved as one ``jax.vmap``-ped batch of diffrax solves of the
    regularised system (smoothed friction plus sticking projection, see
    :class:`~stickslip_jax.Regularisation`), in chunks; the indicators are reductions
    accumulated inside the solver loop.

    **Arguments:**

    - ``system`` (positional): an :class:`~stickslip_jax.models.AbstractBeltSystem`;
      default ``TwoMassBelt()``.
    - parameters by name (``v0=..., T01=...``; any of ``system.parameters()``): a 1-D
      array becomes a dimension coordinate named after the parameter (in the
      system's parameter order), a scalar a fixed value; the others keep the system's
      values. ``classify_grid()`` with nothing at all computes the paper's section
      ``T02 = 19.62`` over ``v0 = 0.1..4.0`` (step 0.1) x ``T01 = 0..50`` (step 1).
    - ``protocol``: a :class:`~stickslip_jax.Protocol` (``t_end = 120`` s,
      ``t_transient = 60`` s, ``alpha = 1/3``, ``delta = 0.1``,
      ``perturbation = 0.005``, ``y0`` (the system's initial state),
      ``twin_components``), or its fields as keywords.
    - ``numerics``: a :class:`~stickslip_jax.Numerics` (``solver = diffrax.Tsit5()``,
      ``rtol``, ``atol`` (``1e-8`` in float64, ``1e-6`` in float32),
      ``max_steps = 200_000``, ``regularisation`` (band ``1e-5`` m/s, ``1e-3`` in
      float32), ``escape_radius = 1e6``, ``dtype = "float64"``), or its fields as
      keywords. Tolerances, band and escape radius are traced (no recompilation);
      ``solver``, ``max_steps``, ``dtype`` and ``twin_components`` compile anew.
    - ``execution``: an :class:`~stickslip_jax.Execution` (``chunk_size``,
      ``memory_budget``, ``process_index``, ``process_count``, ``wait``, ``queue``), or
      its fields as keywords.
    - ``indicators``: a name, an indicator instance or a sequence of them; default
      ``("twin",)``, the paper's test alone. Built in: ``"twin"``
      (:class:`~stickslip_jax.TwinTest`), ``"lyapunov"``
      (:class:`~stickslip_jax.LyapunovExponent`, ``lyapunov`` [s-1] and its own
      ``lyapunov_status``), ``"orbit"`` (:class:`~stickslip_jax.OrbitTest`,
      ``orbit_divergence``, ``orbit_chaotic``, ``orbit_phase_shift``,
      ``orbit_period``), ``"zero_one"``
      (:class:`~stickslip_jax.ZeroOneTest`, ``zero_one`` and ``zero_one_status``),
      ``"maxima"`` (:class:`~stickslip_jax.MaximaIndicator`: the local maxima of ``x_i``
      in the window, ``maxima`` and ``maxima_time`` with a trailing ``maximum``
      dimension, ``n_maxima``, ``maxima_overflow``, ``period_order``, ``period``,
      ``periodicity``), ``"ensemble"`` (:class:`~stickslip_jax.EnsembleTest`: the twin
      test over ``n_twins`` twins as a probability, ``chaos_probability``,
      ``chaos_probability_error``, ``divergence_median``, ``chaos_verdict``,
      ``ensemble_status``); a user's :class:`~stickslip_jax.AbstractIndicator` subclass
      is used as it is.
      Without ``"twin"``, ``divergence``, ``chaotic`` and ``hyperchaotic`` are left out.
    - ``progress``: a ``tqdm.auto`` bar of points done, rate and ETA (compilation
      excluded): a widget in Jupyter, a line on a terminal, a few lines in a log.
    - ``store``: where the finished chunks are streamed to. A path ending in ``.zarr``
      is a Zarr store laid out as the returned Dataset (``xr.open_zarr(store)`` reads it
      lazily, partial while the sweep runs; needs ``stickslip_jax[zarr]``); any other
      path a directory of one netCDF file per chunk (atomically). Calling again with
      the same arguments and ``store`` computes
      only the missing chunks and returns a Dataset identical to an uninterrupted run
      (except ``history``). A store of another configuration is refused with a
      ``StoreError`` naming what differs; a failed write (full disk, read-only
      directory) raises an ``OSError`` and loses nothing already stored. Several
      processes share one store with ``process_index=i, process_count=n``.
    - ``client``: a ``dask.distributed.Client``; its workers compute the chunks as
      tasks (one JAX process per worker) and write them into the Zarr ``store`` (which
      it needs); the result is the local run's, bit for bit, even when a worker dies
      mid-sweep (its tasks are run again). Needs ``stickslip_jax[distributed]``.

    Each pass runs as one queue of solves per local JAX device, ``chunk_size`` lanes
    each (a lane takes the next point as soon as its solve is done; see
    :class:`~stickslip_jax.Execution`, ``queue=False`` for chunks); a point's result
    does not depend on its lanes, the order or the devices (bit for bit, up to 256
    points per chunk on a CPU).

    **Returns** an ``xarray.Dataset`` with dims named after the swept parameters and
    ``oscillator = 1..n``: per point and oscillator ``amplitude`` [m],
    ``max_stick_time`` [s], ``stick_count``, ``stick_fraction``, ``stick_class``
    (0..4), ``brief_stick`` (0/1) and the twin test's ``divergence``, ``chaotic``; per
    point ``hyperchaotic``, ``status`` (0 ok, 1 max_steps_reached, 2 nonfinite,
    3 escaped, 4 solver_error) and ``n_steps``; the other indicators' variables.
    Floats are NaN and flags 0 where ``status != 0`` (their ``ancillary_variables``
    name ``status``); one failed point never stops the sweep. The configuration is in
    the attributes (``config_json`` holds all of it, ``system_template`` the system's
    structure).

    Example:

    >>> import numpy as np, stickslip_jax as ss
    >>> ds = ss.classify_grid(v0=np.array([1.0, 2.5]), T01=30.0, T02=19.62)
    >>> ds.chaotic.sel(oscillator=1).values.tolist()
    [1, 0]
    """
    explicit = system is not None
    system = system_argument(system, "classify_grid")
    values, options = split_arguments(
        "classify_grid",
        system,
        parameters,
        {"protocol": protocol, "numerics": numerics, "execution": execution},
    )
    if not explicit and not values:  # the main job's section
        values = {"v0": paper_axis("v0"), "T01": paper_axis("T01"), "T02": PAPER_SECTION_T02}
    grid = make_grid(system, values)
    if not isinstance(progress, bool):
        raise ValueError(f"`progress` must be True or False, got {progress!r}.")
    prot, num, exe = options["protocol"], options["numerics"], options["execution"]
    dt = np.dtype(num.dtype)
    check_store_arguments(exe, store, client)
    with jax.enable_x64(dt == np.float64):
        prepared = prepare_classification(
            system, grid.size, prot, num, exe, indicators, store=store
        )
        bar = Progress(grid.size, enabled=progress, label="classify_grid")
        config = {
            **system_config(system),
            **{f"param_{k}": v for k, v in grid.scalars.items()},
            "swept": ",".join(grid.axes) if grid.axes else "none",
            **prepared.config,
        }
        outputs = classification_outputs(
            prepared, system, grid, num, exe, config, "classify_grid", store, client, bar
        )

    return build_dataset(
        grid.axes,
        grid.scalars,
        grid_metadata(grid),
        outputs,
        prepared.variables,
        config,
        n=system.n,
        title="stickslip_jax classify_grid",
    )
