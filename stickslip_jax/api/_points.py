"""``classify_points``: the paper's classification at parameter points given one by one."""

from __future__ import annotations

import jax
import numpy as np
import xarray as xr

from ..io import build_dataset, grid_metadata
from ..models import AbstractBeltSystem
from ..numerics import Numerics, Protocol
from ..sweep import Progress, make_points
from ._arguments import Execution, split_arguments, system_argument
from ._classify import (
    check_store_arguments,
    classification_outputs,
    prepare_classification,
    system_config,
)

__all__ = ["classify_points"]


def classify_points(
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
    r"""Classify chaotic/regular and stick-slip/slip-slip motion at scattered parameter
    points: :func:`~stickslip_jax.classify_grid`'s method and results, with the points
    given one by one instead of as the axes of a grid.

    For a sample that is not a grid: points of a Latin hypercube, a refinement near a
    boundary found on a coarse grid, the parameter sets of experiments. All points are
    one batch, compiled as a grid of as many points is (point sets and grids of similar
    sizes share their programs: ``tests/test_points.py``); a point's result is the one a
    grid through it gives, bit for bit.

    **Arguments:** as :func:`~stickslip_jax.classify_grid`'s (``system`` positional,
    ``protocol``, ``numerics``, ``execution``, ``indicators``, ``progress``, ``store``,
    ``client``), except that parameters given as 1-D arrays are *zipped*: they must have
    one length ``N``, and point ``k`` takes the ``k``-th value of each (points may
    repeat); a scalar is fixed at every point; the others keep the system's values.
    A ``store`` (a netCDF folder, or a ``.zarr`` path laid out as the Dataset, its
    dimension ``point``) records which points it holds (their SHA-256 digest in its
    configuration, their values beside it): it is resumed only by a call with the
    same points in the same order (another set is refused with a ``StoreError``),
    split between processes with ``process_index`` / ``process_count``, run on a Dask
    cluster with ``client``, and read back by :func:`~stickslip_jax.io.combine_store`,
    as a grid's.

    **Returns** an ``xarray.Dataset`` with the dimension ``point`` (``0 .. N - 1``) in
    place of the grid's, each varied parameter a coordinate along ``point`` (select
    with ``ds.where(ds.v0 > 1, drop=True)`` or ``ds.swap_dims(point="v0")`` where it
    is unique), the fixed ones scalar coordinates, ``oscillator = 1..n``, and
    ``classify_grid``'s variables and attributes (``swept`` lists the varied
    parameters, ``layout`` is ``"points"``).

    Example:

    >>> import numpy as np, stickslip_jax as ss
    >>> ds = ss.classify_points(v0=np.array([1.0, 2.5]), T01=np.array([30.0, 30.0]))
    >>> ds.chaotic.sel(oscillator=1).values.tolist()
    [1, 0]
    """
    system = system_argument(system, "classify_points")
    values, options = split_arguments(
        "classify_points",
        system,
        parameters,
        {"protocol": protocol, "numerics": numerics, "execution": execution},
    )
    points = make_points(system, values)
    if not isinstance(progress, bool):
        raise ValueError(f"`progress` must be True or False, got {progress!r}.")
    prot, num, exe = options["protocol"], options["numerics"], options["execution"]
    check_store_arguments(exe, store, client)
    dt = np.dtype(num.dtype)
    size = points.size
    with jax.enable_x64(dt == np.float64):
        prepared = prepare_classification(system, size, prot, num, exe, indicators, store=store)
        bar = Progress(size, enabled=progress, label="classify_points")
        config = {
            **system_config(system),
            **{f"param_{k}": v for k, v in points.scalars.items()},
            "swept": ",".join(points.varied) if points.varied else "none",
            "layout": "points",
            **prepared.config,
        }
        outputs = classification_outputs(
            prepared, system, points, num, exe, config, "classify_points", store, client, bar
        )
    return build_dataset(
        points.axes,
        points.scalars,
        grid_metadata(points),
        outputs,
        prepared.variables,
        config,
        n=system.n,
        title="stickslip_jax classify_points",
        along={name: points.points[name] for name in points.varied},
    )
