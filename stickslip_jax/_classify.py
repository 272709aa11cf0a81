"""``classify_grid``: the paper's classification over a parameter grid, as a Dataset."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import xarray as xr

from ._batch import chunk_size_for, run_chunks
from ._chaos import indicators_config, resolve_indicators
from ._dataset import build_dataset
from ._grid import make_grid
from ._model import DEFAULT_PARAMETERS, DEFAULT_Y0
from ._options import (
    DEFAULT_MAX_STEPS,
    check_unknown,
    make_numerics,
    make_protocol,
    numerics_config,
    resolve_dtype,
)
from ._progress import Progress

__all__ = ["PAPER_SECTION_T01", "PAPER_SECTION_T02", "classify_grid", "paper_axis"]

#: The paper's two sections (Figures 3-6).
PAPER_SECTION_T02: float = 19.62
PAPER_SECTION_T01: float = 29.43


def paper_axis(name: str) -> np.ndarray:
    """The grid used for a swept parameter when none is given.

    The paper samples with ``dv0 = 0.1`` and ``dT0i = 1`` but gives no ranges; we use
    ``v0 = 0.1 .. 4.0`` (the paper's named points lie in 0.9 .. 3.4) and
    ``T0i = 0 .. 50`` (they lie in 0.5 .. 41).
    """
    if name == "v0":
        return np.round(np.arange(1, 41) * 0.1, 10)
    if name in ("T01", "T02"):
        return np.arange(0.0, 51.0)
    raise ValueError(f"no paper axis for {name!r}")


def grid_values(v0, T01, T02, **others) -> dict:
    """The parameter values of a grid call: ``v0 = T01 = T02 = None`` is the main job's
    section (``paper_axis`` x ``paper_axis`` at ``T02 = 19.62``); otherwise a ``None``
    of the three takes its ``DEFAULT_PARAMETERS`` value. ``others``: the other model
    parameters, as given."""
    if v0 is None and T01 is None and T02 is None:
        given = {"v0": paper_axis("v0"), "T01": paper_axis("T01"), "T02": PAPER_SECTION_T02}
    else:
        given = {"v0": v0, "T01": T01, "T02": T02}
        given = {k: DEFAULT_PARAMETERS[k] if v is None else v for k, v in given.items()}
    return {**given, **others}


_VALID = (
    "m1, m2, k1, k2, vstar1, vstar2, y0, t_end, t_transient, alpha, delta, perturbation, "
    "twin_components, solver, rtol, atol, max_steps, regularisation, escape_radius, dtype, "
    "chunk_size, memory_budget, progress, store, process_index, process_count, wait, "
    "indicators"
).split(", ")


def classify_grid(
    v0=None,
    T01=None,
    T02=None,
    *,
    m1=DEFAULT_PARAMETERS["m1"],
    m2=DEFAULT_PARAMETERS["m2"],
    k1=DEFAULT_PARAMETERS["k1"],
    k2=DEFAULT_PARAMETERS["k2"],
    vstar1=DEFAULT_PARAMETERS["vstar1"],
    vstar2=DEFAULT_PARAMETERS["vstar2"],
    y0=DEFAULT_Y0,
    t_end: float = 120.0,
    t_transient: float = 60.0,
    alpha: float = 1 / 3,
    delta: float = 0.1,
    perturbation: float = 0.005,
    twin_components=("x1", "x2"),
    solver=None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    regularisation=None,
    escape_radius: float = 1e6,
    dtype="float64",
    chunk_size: int | None = None,
    memory_budget: float = 2**30,
    progress: bool = False,
    store=None,
    process_index: int | None = None,
    process_count: int | None = None,
    wait: float | None = None,
    indicators=("twin",),
    **unknown,
) -> xr.Dataset:
    r"""Classify chaotic/regular and stick-slip/slip-slip motion over a parameter grid.

    The method of Awrejcewicz, Dzyubak & Grebogi (2005), sections 3-5, for the system
    of equation (1) (see :class:`~stickslip_jax.Params`). For every grid point:

    - the nominal trajectory from ``y0`` over ``[0, t_end]``; over the analysis window
      ``[t_transient, t_end]`` the characteristic amplitudes
      :math:`A_i = (\max x_i - \min x_i)/2`;
    - a twin trajectory whose ``twin_components`` start shifted by
      ``perturbation * A_i``; the divergence
      :math:`D_i = \max_{t \in \mathrm{window}} |x_i - \tilde x_i| / A_i`; oscillator
      ``i`` is *chaotic* when :math:`D_i > \alpha` (eq. (6)), *hyper-chaotic* when both
      are;
    - the stick intervals (:math:`\dot x_i = v_0`, eq. (4)) inside the window: the
      longest :math:`\max \Delta t_{st,i}`, their number and the stuck fraction; the
      paper's classes (none, < 0.5, 0.5..2, 2..5, > 5 s) and condition (5)
      :math:`v_0 \max \Delta t_{st,i} > \delta A_i`.

    The grid is solved as one ``jax.vmap``-ped batch of diffrax solves of the
    regularised system (smoothed friction plus sticking projection, see
    :class:`~stickslip_jax.Regularisation`), in chunks of ``chunk_size`` points; the
    indicators are reductions accumulated inside the solver loop.

    **Arguments** (model parameters, SI units; each a scalar or a 1-D array):

    - ``v0``, ``T01``, ``T02``: belt velocity [m/s] and static friction forces [N].
      ``None`` takes the paper's section ``T02 = 19.62`` over ``v0 = 0.1..4.0`` (step
      0.1) x ``T01 = 0..50`` (step 1).
    - ``m1, m2, k1, k2, vstar1, vstar2``: default the paper's 4, 3, 11.77, 7.85, 4, 3.

    Every parameter given as a 1-D array becomes a dimension coordinate named after it
    (in the order ``v0, T01, T02, m1, m2, k1, k2, vstar1, vstar2``); scalars become
    scalar coordinates.

    **Protocol:** ``y0`` (default ``(0.01, 0.5, 0.01, 0.5)``), ``t_end = 120`` s,
    ``t_transient = 60`` s, ``alpha = 1/3``, ``delta = 0.1``, ``perturbation = 0.005``,
    ``twin_components = ("x1", "x2")`` (names from ``("x1", "v1", "x2", "v2")``).

    **Indicators:** ``indicators`` selects the chaos indicators, as names or as
    instances carrying options (see their docstrings); default ``("twin",)``, the
    paper's test alone. All are computed in the same vmapped batch:

    - ``"twin"`` (:class:`~stickslip_jax.TwinTest`): the paper's test above.
    - ``"lyapunov"`` (:class:`~stickslip_jax.LyapunovExponent`): Benettin's largest
      Lyapunov exponent on the same non-smooth flow, ``lyapunov`` [s-1] per point
      (default over 300 s after the transient, tolerances ``1e-10``), with its own
      ``lyapunov_status``.
    - ``"orbit"`` (:class:`~stickslip_jax.OrbitTest`): our phase-aware twin test, the
      twin's divergence from the nominal orbit up to a phase shift,
      ``orbit_divergence`` and ``orbit_chaotic`` (``> alpha``) per oscillator,
      ``orbit_phase_shift`` [s] per point.
    - ``"zero_one"`` (:class:`~stickslip_jax.ZeroOneTest`): the 0-1 test for chaos on
      ``x_i`` sampled every 2 s over 1000 s after the transient, ``zero_one`` (K) per
      oscillator, with its own ``zero_one_status``.

    A failure of the longer Lyapunov or 0-1 solve sets only that indicator to NaN (its
    ``*_status`` says why); ``status`` is that of the twin-test solves.

    Without ``"twin"``, ``divergence``, ``chaotic`` and ``hyperchaotic`` are left out.
    :func:`~stickslip_jax.indicator_agreement` tabulates how the indicators agree.

    **Numerics:** ``solver`` (an explicit adaptive diffrax RK solver, default
    ``diffrax.Tsit5()``), ``rtol``, ``atol`` (default ``1e-8`` in float64, ``1e-6`` in
    float32), ``max_steps`` per solve, ``regularisation`` (a
    :class:`~stickslip_jax.Regularisation` or its band as a float; default band
    ``1e-5`` m/s in float64, ``1e-3`` in float32), ``escape_radius`` (status
    ``escaped`` beyond it), ``dtype`` (``"float64"`` or ``"float32"``; the computation
    runs under ``jax.enable_x64`` accordingly).

    **Execution:** ``chunk_size`` points per vmapped batch (default: as many as fit
    ``memory_budget`` bytes per device, at most 128 on a CPU backend, where a vmapped
    adaptive solve wastes fewer lane-steps in smaller batches, and at most an equal
    share of the points per device), ``progress prints points done,
    rate and ETA to stderr (rewritten in place on a terminal; in a log, a line at most
    every 30 s; a point counts 40 % done once its nominal solve is) and at the end the
    number of points per status. The nominal solves of up to 16 chunks per device run
    first, then their twin solves with the points sorted by the nominal solve's step
    count (lanes of similar cost share a batch). The chunks are
    shared between all local JAX devices, each running whole on the first free one.
    A point's result does not depend on its chunk, the order or the devices (bit for
    bit, up to 256 points per chunk on a CPU).

    **Store** (long sweeps that survive a kill, a full disk or a pre-empted job):

    - ``store``: a directory. Each finished chunk is written there (one netCDF file per
      chunk, atomically) as it completes; calling again with the same arguments and
      ``store`` computes only the missing chunks and returns a Dataset identical to an
      uninterrupted run (except ``history``). A store written by another configuration
      (grid, parameters, protocol, numerics, ``chunk_size`` or versions) is refused
      with a ``StoreError`` (a ``ValueError``) naming what differs; a damaged chunk
      file raises a ``StoreError`` naming it (delete it to recompute it); a failed
      write (full disk, read-only directory) raises an ``OSError`` and loses nothing
      already stored. ``combine_store(path)`` rebuilds the Dataset of a complete store
      from the store alone; ``store_status(path)`` tells what is done.
    - ``process_index``, ``process_count``: split one sweep between processes (hosts,
      GPUs, batch jobs) sharing the store directory: process ``i`` computes the chunks
      whose index is ``i`` modulo ``process_count``, then waits for the others' chunks
      and returns the whole Dataset. Default ``jax.process_index()`` /
      ``jax.process_count()`` (0 and 1 unless ``jax.distributed`` is initialised).
    - ``wait``: how long [s] such a process waits for the other processes' chunks
      (default ``None``: until they are there); after it a ``StoreIncompleteError``
      is raised, its own chunks being stored. A later call with ``process_count=1``
      (or ``combine_store``) assembles the result and computes anything still missing.

    **Returns** an ``xarray.Dataset`` with, per point and oscillator, ``amplitude`` [m],
    ``divergence``, ``chaotic`` (0/1), ``max_stick_time`` [s], ``stick_count``,
    ``stick_fraction``, ``stick_class`` (0..4) and ``brief_stick`` (0/1); per point
    ``hyperchaotic``, ``status`` (0 ok, 1 max_steps_reached, 2 nonfinite, 3 escaped,
    4 solver_error) and ``n_steps``. Floats are NaN and flags 0 where ``status != 0``;
    one failed point never stops the sweep. The configuration is in the attributes
    (``config_json`` holds all of it).

    Example:

    >>> import numpy as np, stickslip_jax as ss
    >>> ds = ss.classify_grid(v0=np.array([1.0, 2.5]), T01=30.0, T02=19.62)
    >>> ds.chaotic.sel(oscillator=1).values.tolist()
    [1, 0]
    """
    check_unknown("classify_grid", unknown, _VALID)
    dt = resolve_dtype(dtype)
    values = grid_values(v0, T01, T02, m1=m1, m2=m2, k1=k1, k2=k2, vstar1=vstar1, vstar2=vstar2)
    grid = make_grid(values)
    if not isinstance(progress, bool):
        raise ValueError(f"`progress` must be True or False, got {progress!r}.")

    with jax.enable_x64(dt == np.float64):
        protocol = make_protocol(
            y0=y0,
            t_end=t_end,
            t_transient=t_transient,
            alpha=alpha,
            delta=delta,
            perturbation=perturbation,
            dtype=dt,
        )
        numerics = make_numerics(
            solver=solver,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            regularisation=regularisation,
            escape_radius=escape_radius,
            twin_components=twin_components,
            dtype=dt,
        )
        resolved = resolve_indicators(
            indicators,
            t_transient=float(protocol.t_transient),
            t_end=float(protocol.t_end),
            dtype=dt,
        )
        numerics = dataclasses.replace(numerics, indicators=resolved)
        size = chunk_size_for(grid.size, chunk_size, memory_budget)
        bar = Progress(grid.size, enabled=progress, label="classify_grid")
        outputs = run_chunks(
            grid.points,
            protocol,
            numerics,
            chunk_size=size,
            dtype=dt,
            on_chunk=bar,
            grid=grid,
            store=store,
            process_index=process_index,
            process_count=process_count,
            wait=wait,
        )

    config = {
        **{f"param_{k}": v for k, v in grid.scalars.items()},
        "swept": ",".join(grid.axes) if grid.axes else "none",
        "y0": [float(v) for v in np.asarray(protocol.y0)],
        "t_end": float(protocol.t_end),
        "t_transient": float(protocol.t_transient),
        "alpha": float(protocol.alpha),
        "delta": float(protocol.delta),
        "perturbation": float(protocol.perturbation),
        "twin_components": ",".join(("x1", "v1", "x2", "v2")[j] for j in numerics.twin_components),
        "chunk_size": size,
        **numerics_config(numerics, dt),
        **indicators_config(numerics.indicators),
    }
    return build_dataset(grid, outputs, config, title="stickslip_jax classify_grid")
