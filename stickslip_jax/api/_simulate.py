"""``simulate``: trajectories on a time grid, for phase portraits and time series."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from .._setup import keep_memory_maps
from ..indicators import CORE_VARIABLES, make_args
from ..io import global_attrs, grid_metadata, parameter_coords
from ..models import AbstractBeltSystem, with_parameters
from ..numerics import (
    NullMonitor,
    Numerics,
    Protocol,
    forces_of,
    protocol_config,
    resolve_numerics,
    resolve_protocol,
    solve_copies,
    step_checks,
)
from ..sweep import BYTES_PER_POINT, Sweep, chunk_size_for, run_chunks, template_of
from ._arguments import Execution, grid_of, split_arguments, system_argument
from ._classify import system_config

__all__ = ["simulate"]


class _Sampler(eqx.Module):
    ts: jax.Array

    def __call__(self, system, protocol, numerics) -> dict:
        args = make_args(system, protocol, numerics)
        out = solve_copies(
            protocol.y0[None],
            args,
            solver=numerics.solver,
            monitor=NullMonitor(),
            rtol=numerics.rtol,
            atol=numerics.atol,
            max_steps=numerics.max_steps,
            ts=self.ts,
        )
        # Samples a failed or escaped solve did not reach are NaN (diffrax fills them
        # with inf), as a failed point's values are in ``classify_grid``.
        q = out.ys["q"][:, 0, :]
        q = jnp.where(jnp.isfinite(q), q, jnp.nan)
        # Stuck: flagged and held (a flagged mass whose force exceeds F_s is breaking
        # away). The flag is interpolated like the state: inside a step that ends with a
        # stick entry (flag 0 -> 1) the mass is still slipping, so only a flag of 1 at
        # both ends of the step counts.
        force = jax.vmap(lambda t, qq: forces_of(system, t, qq[None])[0])(self.ts, q)
        held = jnp.abs(force) <= system.static_limits()[None, :]
        stuck = (out.ys["stuck"][:, 0, :] > 1 - 1e-6) & held
        return {
            "position": q[:, 0::2].T,
            "velocity": q[:, 1::2].T,
            "stuck": stuck.T.astype(jnp.int8),
            "status": out.status,
            "n_steps": out.num_accepted_steps.astype(jnp.int32),
        }


@eqx.filter_jit
def _sample_batch(values, template, sampler: _Sampler, protocol, numerics):
    def one(v):
        return sampler(with_parameters(template, v), protocol, numerics)

    return jax.vmap(one)(values)


def _times(ts, dt_save, t_end: float) -> np.ndarray:
    if ts is None:
        try:
            step = float(dt_save)
        except (TypeError, ValueError) as e:
            raise ValueError(f"`dt_save` must be a number, got {dt_save!r}.") from e
        if not (np.isfinite(step) and 0 < step <= t_end):
            raise ValueError(f"`dt_save` must lie in (0, t_end], got {dt_save!r}.")
        n = int(np.floor(t_end / step + 1e-9))
        ts_np = np.linspace(0.0, n * step, n + 1)
        # ``n * step`` is ``t_end`` up to rounding (``3 * 0.1 > 0.3``, ``3 * 0.3 < 0.9``):
        # the last sample is then ``t_end`` itself, not past it (which the solver
        # refuses) nor a second sample an ulp before it.
        if abs(ts_np[-1] - t_end) <= 1e-9 * step:
            ts_np[-1] = t_end
        elif ts_np[-1] < t_end:
            ts_np = np.append(ts_np, t_end)
        return ts_np
    ts_np = np.asarray(ts, dtype=np.float64)
    if (
        ts_np.ndim != 1
        or ts_np.size == 0
        or not np.all(np.isfinite(ts_np))
        or np.any(np.diff(ts_np) <= 0)
        or ts_np[0] < 0
        or ts_np[-1] > t_end
    ):
        raise ValueError(
            f"`ts` must be a non-empty increasing 1-D array inside [0, t_end], got {ts!r}."
        )
    return ts_np


def simulate(
    system: AbstractBeltSystem | None = None,
    /,
    *,
    ts=None,
    dt_save: float = 0.01,
    layout: str = "grid",
    protocol: Protocol | None = None,
    numerics: Numerics | None = None,
    execution: Execution | None = None,
    **parameters,
) -> xr.Dataset:
    """Trajectories of a system sampled on a time grid.

    Solves the same regularised system as :func:`~stickslip_jax.classify_grid` (same
    defaults; default system the paper's, at its Figure 9 point ``v0 = 2.5, T01 = 30,
    T02 = 19.62``) and samples it by the solver's dense interpolation at ``ts`` (default
    ``0, dt_save, ..., t_end``). Parameters are scalars or 1-D arrays by name exactly as
    in ``classify_grid``; 1-D arrays become batch dimensions (``layout="grid"``, the
    default: crossed, one dimension each), or are zipped into points (``layout="points"``:
    arrays of one length ``N``, point ``k`` takes the ``k``-th value of each, as in
    :func:`~stickslip_jax.classify_points`, for trajectories at the points of a
    ``classify_points`` Dataset). Of the protocol only
    ``t_end`` (default 120 s), ``y0`` and ``t_transient`` (default ``t_end / 2``, kept as
    an attribute: phase portraits show the window after it) matter; ``numerics`` and
    ``execution`` as in ``classify_grid``.

    **Returns** a Dataset with dimensions ``(swept..., oscillator, time)`` (with
    ``layout="points"``: ``(point, oscillator, time)``, each varied parameter a
    coordinate along ``point``):
    ``position`` x_i [m], ``velocity`` x_i' [m/s], ``stuck`` (0/1: the mass is stuck
    to the belt and its applied force is held, ``|F_i| <= F_s,i``), and per point
    ``status`` and ``n_steps``. Where a point's solve failed or escaped (``status`` not
    0), its position and velocity after the solver stopped are NaN and ``stuck`` is 0.

    Example:

    >>> import stickslip_jax as ss
    >>> traj = ss.simulate(v0=2.5, T01=30.0, T02=19.62, t_end=10.0, dt_save=0.5)
    >>> traj.position.dims
    ('oscillator', 'time')
    """
    system = system_argument(system, "simulate")
    keep_memory_maps()  # before compiling: far enough from the process's limit
    defaults = None
    if protocol is None and "t_transient" not in parameters:
        defaults = {"t_transient": 0.5 * float(parameters.get("t_end", 120.0))}
    values, options = split_arguments(
        "simulate",
        system,
        parameters,
        {"protocol": protocol, "numerics": numerics, "execution": execution},
        protocol_defaults=defaults,
    )
    grid = grid_of(system, values, layout)
    prot, num, exe = options["protocol"], options["numerics"], options["execution"]
    dt = np.dtype(num.dtype)
    ts_np = _times(ts, dt_save, prot.t_end)
    with jax.enable_x64(dt == np.float64):
        rprot = resolve_protocol(prot, system, dt)
        rnum = resolve_numerics(num)
        sampler = _Sampler(jnp.asarray(ts_np, dtype=dt))
        # Saved samples: q (2n) and flags (n) per time, twice (solver output and copy).
        per_point = BYTES_PER_POINT + 2 * 3 * system.n * dt.itemsize * len(ts_np)
        size = chunk_size_for(grid.size, exe.chunk_size, exe.memory_budget, per_point)
        sweep = Sweep(_sample_batch, (template_of(system), sampler, rprot, rnum), size, dt)
        outputs = run_chunks(sweep, grid.points)

    dims = tuple(grid.axes)
    shape = grid.shape
    n = system.n
    along = None if grid.varied is None else {k: grid.points[k] for k in grid.varied}
    coords = parameter_coords(grid.axes, grid.scalars, grid_metadata(grid), n, along=along)
    coords["time"] = xr.Variable("time", ts_np, {"long_name": "time", "units": "s"})
    per = (*dims, "oscillator", "time")
    status_attrs = next(v.attrs for v in CORE_VARIABLES if v.name == "status")
    data_vars = {
        "position": xr.Variable(
            per, outputs["position"].reshape(*shape, n, -1), {"long_name": "position", "units": "m"}
        ),
        "velocity": xr.Variable(
            per,
            outputs["velocity"].reshape(*shape, n, -1),
            {"long_name": "velocity", "units": "m s-1"},
        ),
        "stuck": xr.Variable(
            per,
            outputs["stuck"].reshape(*shape, n, -1),
            {
                "long_name": "mass stuck to the belt",
                "units": "1",
                "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "slipping stuck",
            },
        ),
        "status": xr.Variable(dims, outputs["status"].reshape(shape), status_attrs),
        "n_steps": xr.Variable(
            dims,
            outputs["n_steps"].reshape(shape),
            {"long_name": "accepted solver steps", "units": "1"},
        ),
    }
    config = {
        **system_config(system),
        **protocol_config(rprot, system.state_names()),
        **num.config(),
        **step_checks(system),
        "swept": ",".join(grid.axes if along is None else along) or "none",
        "layout": layout,
    }
    for key in ("alpha", "delta", "perturbation", "twin_components"):
        config.pop(key)
    return xr.Dataset(
        data_vars, coords=coords, attrs=global_attrs("stickslip_jax simulate", config)
    )
