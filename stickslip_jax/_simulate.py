"""``simulate``: trajectories on a time grid, for phase portraits and time series."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from ._batch import BYTES_PER_POINT, chunk_size_for, run_chunks
from ._dataset import VARIABLE_ATTRS, global_attrs, parameter_coords
from ._grid import make_grid
from ._indicators import Numerics, Protocol, make_args, status_of
from ._model import DEFAULT_PARAMETERS, DEFAULT_Y0, Params, spring_forces
from ._options import (
    DEFAULT_MAX_STEPS,
    check_unknown,
    make_numerics,
    make_protocol,
    numerics_config,
    resolve_dtype,
)
from ._solve import NullMonitor, solve_copies

__all__ = ["simulate"]

_VALID = (
    "m1, m2, k1, k2, vstar1, vstar2, y0, t_end, t_transient, dt_save, ts, solver, rtol, "
    "atol, max_steps, regularisation, escape_radius, dtype, chunk_size, memory_budget"
).split(", ")


class _Sampler(eqx.Module):
    ts: jax.Array

    def __call__(self, params: Params, protocol: Protocol, numerics: Numerics) -> dict:
        args = make_args(params, protocol, numerics)
        out = solve_copies(
            protocol.y0[None],
            args,
            solver=numerics.solver,
            monitor=NullMonitor(),
            rtol=numerics.rtol,
            atol=numerics.atol,
            max_steps=numerics.max_steps,
            escape_radius=numerics.escape_radius,
            ts=self.ts,
        )
        q = out.ys["q"][:, 0, :]
        # Stuck: flagged and held (a flagged mass whose force exceeds T0i is breaking away).
        # The flag is interpolated like the state: inside a step that ends with a stick
        # entry (flag 0 -> 1) the mass is still slipping, so only a flag of 1 at both ends
        # of the step counts.
        held = jax.vmap(lambda x: jnp.abs(spring_forces(params, x)) <= params.T0)(q[:, 0::2])
        stuck = (out.ys["stuck"][:, 0, :] > 1 - 1e-6) & held
        return {
            "position": q[:, 0::2].T,
            "velocity": q[:, 1::2].T,
            "stuck": stuck.T.astype(jnp.int8),
            "status": status_of(out),
            "n_steps": out.num_accepted_steps.astype(jnp.int32),
        }


@eqx.filter_jit
def _sample_batch(sampler: _Sampler, params: Params, protocol: Protocol, numerics: Numerics):
    return jax.vmap(sampler, in_axes=(0, None, None))(params, protocol, numerics)


def simulate(
    v0=DEFAULT_PARAMETERS["v0"],
    T01=DEFAULT_PARAMETERS["T01"],
    T02=DEFAULT_PARAMETERS["T02"],
    *,
    m1=DEFAULT_PARAMETERS["m1"],
    m2=DEFAULT_PARAMETERS["m2"],
    k1=DEFAULT_PARAMETERS["k1"],
    k2=DEFAULT_PARAMETERS["k2"],
    vstar1=DEFAULT_PARAMETERS["vstar1"],
    vstar2=DEFAULT_PARAMETERS["vstar2"],
    y0=DEFAULT_Y0,
    t_end: float = 120.0,
    t_transient: float | None = None,
    dt_save: float = 0.01,
    ts=None,
    solver=None,
    rtol: float | None = None,
    atol: float | None = None,
    max_steps: int = DEFAULT_MAX_STEPS,
    regularisation=None,
    escape_radius: float = 1e6,
    dtype="float64",
    chunk_size: int | None = None,
    memory_budget: float = 2**30,
    **unknown,
) -> xr.Dataset:
    """Trajectories of equation (1) sampled on a time grid.

    Solves the same regularised system as :func:`~stickslip_jax.classify_grid` (same
    defaults) and samples it by the solver's dense interpolation at ``ts`` (default
    ``0, dt_save, ..., t_end``). Parameters are scalars or 1-D arrays exactly as in
    ``classify_grid`` (defaults: the paper's regular point of Figure 9,
    ``v0 = 2.5, T01 = 30, T02 = 19.62``); 1-D arrays become batch dimensions.

    **Returns** a Dataset with dimensions ``(swept..., oscillator, time)``:
    ``position`` x_i [m], ``velocity`` x_i' [m/s], ``stuck`` (0/1: the mass is stuck
    to the belt and its spring force is held, ``|F_i| <= T0i``), and per point
    ``status`` and ``n_steps``; ``t_transient`` (default ``t_end / 2``, the paper's
    protocol) is an attribute: phase portraits show the window after it by default.

    Example:

    >>> import stickslip_jax as ss
    >>> traj = ss.simulate(v0=2.5, T01=30.0, T02=19.62, t_end=10.0, dt_save=0.5)
    >>> traj.position.dims
    ('oscillator', 'time')
    """
    check_unknown("simulate", unknown, _VALID)
    dt = resolve_dtype(dtype)
    values = {"v0": v0, "T01": T01, "T02": T02, "m1": m1, "m2": m2, "k1": k1, "k2": k2}
    values |= {"vstar1": vstar1, "vstar2": vstar2}
    grid = make_grid(values)
    if t_transient is None:
        t_transient = 0.5 * float(t_end)
    with jax.enable_x64(dt == np.float64):
        protocol = make_protocol(
            y0=y0,
            t_end=t_end,
            t_transient=t_transient,
            alpha=0.5,
            delta=0.5,
            perturbation=0.005,
            dtype=dt,
        )
        if ts is None:
            step = float(dt_save)
            if not (np.isfinite(step) and 0 < step <= float(t_end)):
                raise ValueError(f"`dt_save` must lie in (0, t_end], got {dt_save!r}.")
            n = int(np.floor(float(t_end) / step + 1e-9))
            ts_np = np.linspace(0.0, n * step, n + 1)
            if ts_np[-1] < float(t_end):
                ts_np = np.append(ts_np, float(t_end))
        else:
            ts_np = np.asarray(ts, dtype=np.float64)
            if (
                ts_np.ndim != 1
                or ts_np.size == 0
                or not np.all(np.isfinite(ts_np))
                or np.any(np.diff(ts_np) <= 0)
                or ts_np[0] < 0
                or ts_np[-1] > float(t_end)
            ):
                raise ValueError(
                    f"`ts` must be a non-empty increasing 1-D array inside [0, t_end], got {ts!r}."
                )
        numerics = make_numerics(
            solver=solver,
            rtol=rtol,
            atol=atol,
            max_steps=max_steps,
            regularisation=regularisation,
            escape_radius=escape_radius,
            dtype=dt,
        )
        sampler = _Sampler(jnp.asarray(ts_np, dtype=dt))
        # Saved samples: q (4) and flags (2) per time, twice (solver output and copy).
        per_point = BYTES_PER_POINT + 2 * 6 * np.dtype(dt).itemsize * len(ts_np)
        size = chunk_size_for(grid.size, chunk_size, memory_budget, per_point)
        outputs = run_chunks(
            grid.points,
            protocol,
            numerics,
            chunk_size=size,
            dtype=dt,
            fn=lambda p, pr, nu: _sample_batch(sampler, p, pr, nu),
        )

    dims = tuple(grid.axes)
    shape = grid.shape
    coords = parameter_coords(grid)
    coords["time"] = xr.Variable("time", ts_np, {"long_name": "time", "units": "s"})
    per = (*dims, "oscillator", "time")
    data_vars = {
        "position": xr.Variable(
            per, outputs["position"].reshape(*shape, 2, -1), {"long_name": "position", "units": "m"}
        ),
        "velocity": xr.Variable(
            per,
            outputs["velocity"].reshape(*shape, 2, -1),
            {"long_name": "velocity", "units": "m s-1"},
        ),
        "stuck": xr.Variable(
            per,
            outputs["stuck"].reshape(*shape, 2, -1),
            {
                "long_name": "mass stuck to the belt",
                "units": "1",
                "flag_values": np.array([0, 1], dtype=np.int8),
                "flag_meanings": "slipping stuck",
            },
        ),
        "status": xr.Variable(
            dims,
            outputs["status"].reshape(shape),
            VARIABLE_ATTRS["status"],
        ),
        "n_steps": xr.Variable(
            dims,
            outputs["n_steps"].reshape(shape),
            {"long_name": "accepted solver steps", "units": "1"},
        ),
    }
    config = {
        "y0": [float(v) for v in np.asarray(protocol.y0)],
        "t_end": float(t_end),
        "t_transient": float(t_transient),
        **numerics_config(numerics, dt),
    }
    return xr.Dataset(
        data_vars, coords=coords, attrs=global_attrs("stickslip_jax simulate", config)
    )
