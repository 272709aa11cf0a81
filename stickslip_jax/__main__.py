"""The main job: classify one section of the paper's parameter space.

``python -m stickslip_jax`` (or the ``stickslip-jax`` console script) with no arguments
computes the paper's section ``T02 = 19.62`` over ``v0 = 0.1 .. 4.0`` (step 0.1) x
``T01 = 0 .. 50`` (step 1), shows progress, writes a netCDF file and a PNG map (chaos
and stick class per oscillator) and prints a short summary. ``--section T01=29.43``
gives the paper's other section, over ``v0`` x ``T02``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["init_cpu_devices", "main", "parse_range", "summary"]

_DEVICE_COUNT_FLAG = "--xla_force_host_platform_device_count"


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def init_cpu_devices(n: int) -> int:
    """Start JAX with ``n`` CPU devices, one per core, and return the local device count.

    ``classify_grid`` shares its chunks between all local devices, and a CPU device
    runs its while-loop on one core, so on a CPU ``n`` devices use ``n`` cores (the
    section: about half the time with 2 devices as with 1, on 2 cores, same results;
    benchmarks/RESULTS.md). XLA reads the device count when the backend starts,
    so this sets ``XLA_FLAGS`` only for that moment, and does nothing when JAX has
    already started, when ``XLA_FLAGS`` already sets a device count, or for ``n <= 1``.
    On a GPU machine it only adds CPU devices; the GPU stays the default backend.
    """
    import jax

    old = os.environ.get("XLA_FLAGS")
    if n > 1 and _DEVICE_COUNT_FLAG not in (old or ""):
        os.environ["XLA_FLAGS"] = f"{old or ''} {_DEVICE_COUNT_FLAG}={n}".strip()
    try:
        return jax.local_device_count()
    finally:
        if old is None:
            os.environ.pop("XLA_FLAGS", None)
        else:
            os.environ["XLA_FLAGS"] = old


def parse_range(text: str) -> np.ndarray:
    """``"start:stop:step"`` (inclusive stop), ``"a,b,c"`` or a single number."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if step <= 0 or stop < start:
                raise ValueError
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            return np.round(start + step * np.arange(n), 10)
        values = [float(p) for p in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected 'start:stop:step', 'a,b,c' or a number, got {text!r}"
        ) from None
    return np.asarray(values)


def _section(text: str) -> tuple[str, float]:
    name, _, value = text.partition("=")
    if name not in ("T01", "T02") or not value:
        raise argparse.ArgumentTypeError(f"expected T02=VALUE or T01=VALUE, got {text!r}")
    try:
        return name, float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad section value in {text!r}") from None


def summary(ds) -> str:
    """A short text summary of a classification Dataset."""
    from ._indicators import STATUS_MEANINGS, STICK_CLASS_MEANINGS

    ok = ds.status == 0
    n = int(ds.status.size)
    n_ok = int(ok.sum())
    lines = [f"points: {n} ({n_ok} ok)"]
    for name, code in zip(STATUS_MEANINGS, range(len(STATUS_MEANINGS)), strict=True):
        count = int((ds.status == code).sum())
        if code and count:
            lines.append(f"  status {name}: {count}")
    c1 = (ds.chaotic.sel(oscillator=1) == 1) & ok
    c2 = (ds.chaotic.sel(oscillator=2) == 1) & ok
    lines.append(
        f"chaotic: oscillator 1 {int(c1.sum())}, oscillator 2 {int(c2.sum())}, "
        f"both (hyper-chaotic) {int((c1 & c2).sum())}, only 1 {int((c1 & ~c2).sum())}, "
        f"only 2 {int((~c1 & c2).sum())}"
    )
    for osc in (1, 2):
        cls = ds.stick_class.sel(oscillator=osc).where(ok)
        counts = ", ".join(
            f"{m} {int((cls == k).sum())}" for k, m in enumerate(STICK_CLASS_MEANINGS)
        )
        brief = int(((ds.brief_stick.sel(oscillator=osc) == 1) & ok).sum())
        lines.append(f"stick classes, oscillator {osc}: {counts}; condition (5) holds at {brief}")
    chaotic_any = (c1 | c2).sum()
    if int(chaotic_any):
        stick_slip = (
            (c1 | c2)
            & ((ds.stick_class.sel(oscillator=1) > 0) | (ds.stick_class.sel(oscillator=2) > 0))
        ).sum()
        lines.append(
            f"chaotic points with stick-slip: {int(stick_slip)} of {int(chaotic_any)} "
            f"({100 * float(stick_slip) / float(chaotic_any):.0f}%)"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m stickslip_jax",
        description="Classify chaotic/regular and stick-slip/slip-slip motion over a section "
        "of (v0, T01, T02) (Awrejcewicz, Dzyubak & Grebogi 2005).",
    )
    parser.add_argument(
        "--section",
        type=_section,
        default=("T02", 19.62),
        help="the fixed friction force: T02=19.62 (default, sweeps v0 x T01) or "
        "T01=29.43 (sweeps v0 x T02)",
    )
    parser.add_argument(
        "--v0", type=parse_range, default=None, help="v0 grid (default 0.1:4.0:0.1)"
    )
    parser.add_argument(
        "--T0", type=parse_range, default=None, help="grid of the swept T0 (default 0:50:1)"
    )
    parser.add_argument(
        "--output", type=Path, default=Path("stickslip_output"), help="output directory"
    )
    parser.add_argument("--chunk-size", type=int, default=None, help="points per vmapped batch")
    parser.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    parser.add_argument("--rtol", type=float, default=None)
    parser.add_argument("--atol", type=float, default=None)
    parser.add_argument(
        "--cpu-devices",
        type=int,
        default=_available_cores(),
        help="JAX CPU devices to share the sweep between, one per core "
        "(default: the cores available, here %(default)s; 1: one device)",
    )
    parser.add_argument("--no-progress", action="store_true", help="do not show progress")
    parser.add_argument("--no-plot", action="store_true", help="do not write the PNG map")
    args = parser.parse_args(argv)
    if args.cpu_devices < 1:
        parser.error(f"--cpu-devices must be at least 1, got {args.cpu_devices}")
    devices = init_cpu_devices(args.cpu_devices)

    import stickslip_jax as ss

    fixed, value = args.section
    swept = "T01" if fixed == "T02" else "T02"
    v0 = ss.paper_axis("v0") if args.v0 is None else args.v0
    t0 = ss.paper_axis(swept) if args.T0 is None else args.T0
    grid = {"v0": v0, swept: t0, fixed: value}
    print(
        f"stickslip_jax {ss.__version__}: section {fixed} = {value}, "
        f"v0 {v0[0]}..{v0[-1]} ({len(v0)}) x {swept} {t0[0]}..{t0[-1]} ({len(t0)}) "
        f"= {len(v0) * len(t0)} points on {devices} device(s)",
        flush=True,
    )
    start = time.perf_counter()
    ds = ss.classify_grid(
        **grid,
        dtype=args.dtype,
        rtol=args.rtol,
        atol=args.atol,
        chunk_size=args.chunk_size,
        progress=not args.no_progress,
    )
    elapsed = time.perf_counter() - start
    args.output.mkdir(parents=True, exist_ok=True)
    stem = f"section_{fixed}_{value:g}"
    nc = args.output / f"{stem}.nc"
    ds.to_netcdf(nc)
    print(f"wrote {nc}")
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        from .plotting import plot_classification

        result = plot_classification(ds, x="v0", y=swept)
        png = args.output / f"{stem}.png"
        result.fig.savefig(png, dpi=110, bbox_inches="tight")
        print(f"wrote {png}")
    print(f"computed in {elapsed:.1f} s (including compilation)")
    print(summary(ds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
