"""A classification given to ``sensitivity_map``: is it of the map's system, grid or
points, and protocol?"""

from __future__ import annotations

import json

import numpy as np
import xarray as xr

from ..models import AbstractBeltSystem
from ..sweep import Grid

__all__ = ["check_classification"]


def _classification_config(ds: xr.Dataset) -> dict:
    """What ``classify_grid`` wrote of its configuration: the flat attributes, updated
    from ``config_json`` where it can be read (it holds them all, lists included)."""
    config = dict(ds.attrs)
    text = ds.attrs.get("config_json")
    if isinstance(text, str):
        try:
            parsed = json.loads(text)
        except json.JSONDecodeError:
            parsed = None
        if isinstance(parsed, dict):
            config.update(parsed)
    return config


def _close(a, b, rtol: float) -> bool:
    try:
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=rtol, atol=rtol))


def _check_title(config: dict, points: bool) -> None:
    """A Dataset of the library names its function in its title: the one of the layout."""
    title = config.get("title")
    if not (isinstance(title, str) and title.startswith("stickslip_jax")):
        return
    function = title.removeprefix("stickslip_jax ")
    wanted = "classify_points" if points else "classify_grid"
    if function == wanted:
        return
    hint = {
        "classify_points": " (call the map with layout='points')",
        "classify_grid": " (call the map with layout='grid', the default)",
    }.get(function, "")
    raise ValueError(f"`classification` is a Dataset of {function!r}, not of {wanted}{hint}.")


def _check_axes(ds: xr.Dataset, grid: Grid) -> None:
    """The grid's axes (or the single ``point`` axis) with the same values, and for
    points each varied parameter a coordinate along ``point`` with the same values."""
    for name, axis in grid.axes.items():
        if name not in ds.dims:
            raise ValueError(f"`classification` does not have the grid's `{name}` axis.")
        if not (name in ds.coords and _close(ds[name].values, axis, 1e-12)):
            raise ValueError(
                f"`classification`'s `{name}` axis differs from the grid's: "
                f"{ds[name].values if name in ds.coords else 'no coordinate'} vs {axis}."
            )
    for name in grid.varied or ():
        if not (name in ds.coords and ds[name].dims == ("point",)):
            raise ValueError(f"`classification` does not give `{name}` along `point`.")
        if not _close(ds[name].values, grid.points[name], 1e-12):
            raise ValueError(
                f"`classification`'s `{name}` differs from the map's points: "
                f"{ds[name].values} vs {grid.points[name]}."
            )
    for var, own in (("status", ()), ("chaotic", ("oscillator",))):
        extra = [d for d in ds[var].dims if d not in grid.axes and d not in own]
        if extra:
            raise ValueError(
                f"`classification`'s `{var}` has dimensions {extra} that the grid lacks."
            )


def check_classification(ds, grid: Grid, system: AbstractBeltSystem, cfg, y0: np.ndarray) -> None:
    """``ds`` is a classification of ``system`` on ``grid`` with the map's protocol: of
    ``classify_grid`` for a grid, of ``classify_points`` for points
    (``grid.varied`` not ``None``).

    Its dims and coordinates decide (they are what ``classify_grid`` writes; a hand-made
    Dataset with only ``chaotic``, ``status`` and the swept axes passes); its attributes
    (``config_json``, else the flat ones) are compared where present: the system's class,
    ``n_oscillators``, the fixed parameters (``param_<name>``) and the protocol
    (``y0``, ``t_end``, ``t_transient``). The classification's own options (twin test,
    solver, tolerances, dtype) are its own and not compared. Raises a ``ValueError``
    naming the first mismatch.
    """
    if not isinstance(ds, xr.Dataset) or "chaotic" not in ds or "status" not in ds:
        raise ValueError(
            "`classification` must be a Dataset of classify_grid (of classify_points for "
            "points) with `chaotic` and `status` "
            "(computed with the twin test: indicators must include 'twin')."
        )
    config = _classification_config(ds)
    cls_name = type(system).__name__
    _check_title(config, grid.varied is not None)
    if "system" in config and config["system"] != cls_name:
        raise ValueError(
            f"`classification` is of a {config['system']}, the map's system is a {cls_name}."
        )
    n = system.n
    n_cls = ds.sizes.get("oscillator", config.get("n_oscillators"))
    if "oscillator" not in ds["chaotic"].dims or n_cls != n or config.get("n_oscillators", n) != n:
        raise ValueError(
            f"`classification` has {n_cls} oscillator(s) (`chaotic` over dims "
            f"{list(ds['chaotic'].dims)}), the map's {cls_name} has {n}."
        )
    names = system.parameters()
    dtype = config.get("dtype", "float64")
    rtol = 8 * float(np.finfo(dtype if dtype in ("float32", "float64") else "float64").eps)
    _check_axes(ds, grid)

    # The parameters: a classify_grid Dataset names all its system's, none other.
    given = {k.removeprefix("param_") for k in config if k.startswith("param_")}
    foreign = sorted(given - set(names))
    if foreign:
        raise ValueError(
            f"`classification` has parameters {foreign} that the map's {cls_name} lacks "
            f"(its parameters: {', '.join(names)})."
        )
    if given or "swept" in config:
        missing = [
            k for k in grid.scalars if k not in given and not (k in ds.coords and k not in ds.dims)
        ]
        if missing:
            raise ValueError(f"`classification` does not give the fixed parameters {missing}.")
    for name, value in grid.scalars.items():
        if name in ds.coords and ds[name].ndim == 0:
            theirs = ds[name].values
        elif name in given:
            theirs = config[f"param_{name}"]
        else:
            continue
        if not _close(theirs, value, rtol):
            raise ValueError(
                f"`classification` was computed at {name} = {theirs}, the map at {name} = {value}."
            )

    # The protocol of the nominal solve: the same initial state and time window.
    for key, ours in (("y0", y0), ("t_end", cfg.t_end), ("t_transient", cfg.t_transient)):
        if key in config and not _close(config[key], ours, rtol):
            theirs = np.asarray(config[key]).tolist()
            raise ValueError(
                f"`classification` was computed with {key} = {theirs}, the map with "
                f"{key} = {np.asarray(ours).tolist()}."
            )
