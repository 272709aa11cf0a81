"""The main job: classify one section of the paper's parameter space.

``python -m stickslip_jax`` (or the ``stickslip-jax`` console script) with no arguments
computes the paper's section ``T02 = 19.62`` over ``v0 = 0.1 .. 4.0`` (step 0.1) x
``T01 = 0 .. 50`` (step 1), shows progress, writes a netCDF file and a PNG map (chaos
and stick class per oscillator) and prints a short summary. ``--section T01=29.43``
gives the paper's other section, over ``v0`` x ``T02``; ``--model single_mass`` and
``--model chain`` the other built-in systems, ``--grid NAME=RANGE`` and
``--set NAME=VALUE`` any parameter (``--grid`` gives every axis: not with ``--v0`` or
``--T0``; ``--section`` then only fixes its value). Every argument is checked, and the
output directory made, before anything is computed: a bad one is a usage error (exit 2).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ._setup import available_cores

__all__ = ["MODELS", "init_cpu_devices", "main", "parse_range", "summary"]

_DEVICE_COUNT_FLAG = "--xla_force_host_platform_device_count"


def init_cpu_devices(n: int) -> int:
    """Start JAX with ``n`` CPU devices, one per core, and return the local device count.

    ``classify_grid`` shares its chunks between all local devices, and a CPU device
    runs its while-loop on one core, so on a CPU ``n`` devices use ``n`` cores (the
    section: about half the time with 2 devices as with 1, on 2 cores, same results;
    benchmarks/RESULTS.md). Importing the package already asks for one device per
    core (``stickslip_jax._setup``); this sets ``jax_num_cpu_devices`` to ``n`` instead,
    and does nothing when JAX has already started or when ``XLA_FLAGS`` sets a device
    count. On a GPU machine it only changes the CPU devices; the GPU stays the default
    backend.
    """
    import jax

    if _DEVICE_COUNT_FLAG not in os.environ.get("XLA_FLAGS", ""):
        with contextlib.suppress(RuntimeError):  # JAX has started: too late to change
            jax.config.update("jax_num_cpu_devices", int(n))
    return jax.local_device_count()


#: The most values of one axis: a range beyond it is a typo (``0:50:1e-9``), not a grid.
MAX_AXIS = 1_000_000
#: How many oscillators the map draws (a longer chain: the first ones; all are in the file).
_MAP_OSCILLATORS = 4


def parse_range(text: str) -> np.ndarray:
    """``"start:stop:step"`` (inclusive stop), ``"a,b,c"`` or a single number."""
    try:
        if ":" in text:
            start, stop, step = (float(p) for p in text.split(":"))
            if not np.isfinite([start, stop, step]).all() or step <= 0 or stop < start:
                raise ValueError
            n = int(np.floor((stop - start) / step + 1e-9)) + 1
            if n > MAX_AXIS:
                raise argparse.ArgumentTypeError(
                    f"{text!r} has {n} values, more than {MAX_AXIS}; check the step"
                )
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


def _assignment(text: str) -> tuple[str, np.ndarray]:
    name, _, value = text.partition("=")
    if not name or not value:
        raise argparse.ArgumentTypeError(f"expected NAME=RANGE, got {text!r}")
    return name, parse_range(value)


#: The built-in models of ``--model`` and their default grids (two axes each).
MODELS = ("two_mass", "single_mass", "chain")


def _model(name: str, blocks: int):
    from .models import InverseVelocity, SingleMassBelt, SpringBlockChain, TwoMassBelt

    if name == "two_mass":
        return TwoMassBelt()
    if name == "single_mass":
        return SingleMassBelt()
    return SpringBlockChain(blocks, friction=InverseVelocity(static=1.0, delta=3.0))


def _default_grid(name: str) -> dict[str, np.ndarray]:
    if name == "single_mass":  # Coulomb(static=1): v0 x kinetic level
        return {"v0": parse_range("0.1:2.0:0.1"), "kinetic": parse_range("0.1:1.0:0.1")}
    return {"v0": parse_range("0.1:2.0:0.1"), "delta": parse_range("0.5:5.0:0.5")}


def summary(ds) -> str:
    """A short text summary of a classification Dataset (any number of oscillators)."""
    from .indicators import STICK_CLASS_MEANINGS
    from .numerics import STATUS_MEANINGS

    ok = ds.status == 0
    n = int(ds.status.size)
    lines = [f"points: {n} ({int(ok.sum())} ok)"]
    for code, name in enumerate(STATUS_MEANINGS):
        count = int((ds.status == code).sum())
        if code and count:
            lines.append(f"  status {name}: {count}")
    oscillators = [int(o) for o in ds.oscillator.values]
    if "chaotic" in ds:
        chaotic = (ds.chaotic == 1) & ok
        per = ", ".join(
            f"oscillator {o} {int(chaotic.sel(oscillator=o).sum())}" for o in oscillators
        )
        n_chaotic = chaotic.sum("oscillator")
        line = f"chaotic: {per}"
        if len(oscillators) == 2:
            c1, c2 = chaotic.sel(oscillator=1), chaotic.sel(oscillator=2)
            line += (
                f", both (hyper-chaotic) {int((c1 & c2).sum())}, only 1 "
                f"{int((c1 & ~c2).sum())}, only 2 {int((~c1 & c2).sum())}"
            )
        elif len(oscillators) > 2:
            line += f", at least two (hyper-chaotic) {int((n_chaotic >= 2).sum())}"
        lines.append(line)
    for osc in oscillators:
        cls = ds.stick_class.sel(oscillator=osc).where(ok)
        counts = ", ".join(
            f"{m} {int((cls == k).sum())}" for k, m in enumerate(STICK_CLASS_MEANINGS)
        )
        brief = int(((ds.brief_stick.sel(oscillator=osc) == 1) & ok).sum())
        lines.append(f"stick classes, oscillator {osc}: {counts}; condition (5) holds at {brief}")
    if "chaotic" in ds:
        chaotic_any = chaotic.any("oscillator")
        if int(chaotic_any.sum()):
            stick_slip = (chaotic_any & (ds.stick_class > 0).any("oscillator")).sum()
            lines.append(
                f"chaotic points with stick-slip: {int(stick_slip)} of {int(chaotic_any.sum())} "
                f"({100 * float(stick_slip) / float(chaotic_any.sum()):.0f}%)"
            )
    return "\n".join(lines)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m stickslip_jax",
        description="Classify chaotic/regular and stick-slip/slip-slip motion over a grid of "
        "parameters (Awrejcewicz, Dzyubak & Grebogi 2005); by default the paper's section "
        "T02 = 19.62 over v0 x T01. Every argument is checked before anything is computed.",
    )
    parser.add_argument(
        "--model",
        choices=MODELS,
        default="two_mass",
        help="the system: the paper's two masses (default), a single mass with Coulomb "
        "friction, or a spring-block chain (--blocks) with velocity-weakening friction",
    )
    parser.add_argument("--blocks", type=int, default=None, help="blocks of --model chain (5)")
    parser.add_argument(
        "--section",
        type=_section,
        default=None,
        metavar="NAME=VALUE",
        help="two_mass: the fixed friction force, T02=19.62 (default, sweeps v0 x T01) or "
        "T01=29.43 (sweeps v0 x T02); with --grid it only fixes that value, as --set does",
    )
    parser.add_argument(
        "--v0",
        type=parse_range,
        default=None,
        help="two_mass: v0 grid of the section (default 0.1:4.0:0.1); not with --grid",
    )
    parser.add_argument(
        "--T0",
        type=parse_range,
        default=None,
        help="two_mass: grid of the section's swept T0 (0:50:1); not with --grid",
    )
    parser.add_argument(
        "--grid",
        type=_assignment,
        action="append",
        default=[],
        metavar="NAME=RANGE",
        help="a grid axis of any parameter, once per name (repeatable); replaces the model's "
        "default grid (and --v0/--T0: give every axis this way); the other parameters keep "
        "the model's values unless --set (or --section) fixes them. The PNG map draws one "
        "or two axes: with more it is left out, with a note",
    )
    parser.add_argument(
        "--set",
        type=_assignment,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a fixed parameter value, once per name (repeatable); not a swept parameter",
    )
    parser.add_argument(
        "--output",
        type=Path,
        default=Path("stickslip_output"),
        help="output directory (created and checked for writing before computing)",
    )
    parser.add_argument("--chunk-size", type=int, default=None, help="points per vmapped batch")
    parser.add_argument("--dtype", choices=("float64", "float32"), default="float64")
    parser.add_argument("--rtol", type=float, default=None)
    parser.add_argument("--atol", type=float, default=None)
    parser.add_argument(
        "--cpu-devices",
        type=int,
        default=available_cores(),
        help="JAX CPU devices to share the sweep between, one per core "
        "(default: the cores available, here %(default)s; 1: one device)",
    )
    parser.add_argument("--no-progress", action="store_true", help="do not show progress")
    parser.add_argument("--no-plot", action="store_true", help="do not write the PNG map")
    return parser


def _twice(option: str, pairs) -> None:
    names = [name for name, _ in pairs]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{option} {repeated[0]}= given more than once; give each name once")


def _layout(args) -> tuple[dict[str, np.ndarray], dict[str, float], str, str]:
    """The grid axes, fixed values, file stem and title of the arguments, or a
    ``ValueError`` for a combination the main job refuses (no argument is dropped)."""
    if args.cpu_devices < 1:
        raise ValueError(f"--cpu-devices must be at least 1, got {args.cpu_devices}")
    if args.blocks is not None and args.model != "chain":
        raise ValueError("--blocks belongs to --model chain")
    if args.blocks is not None and args.blocks < 1:
        raise ValueError(f"--blocks must be at least 1, got {args.blocks}")
    if args.model != "two_mass" and (args.v0 is not None or args.T0 is not None):
        raise ValueError("--v0 and --T0 belong to --model two_mass; use --grid NAME=RANGE")
    if args.model != "two_mass" and args.section is not None:
        raise ValueError(
            "--section belongs to --model two_mass; fix a parameter with --set NAME=VALUE"
        )
    if args.grid and (args.v0 is not None or args.T0 is not None):
        raise ValueError(
            "--v0 and --T0 give the section's axes, which --grid replaces: give every axis "
            "as --grid NAME=RANGE (e.g. --grid v0=1.5 --grid T01=1,2)"
        )
    _twice("--grid", args.grid)
    _twice("--set", args.set)
    for name, values in args.set:
        if values.size != 1:
            raise ValueError(f"--set {name}= takes one value, got {values.tolist()}")
    default = not args.grid and args.model != "two_mass"  # the model's default grid
    grid = _default_grid(args.model) if default else dict(args.grid)
    fixed = {name: float(values[0]) for name, values in args.set}
    both = [name for name in fixed if name in grid]
    if both and default:
        raise ValueError(
            f"--set {both[0]}= fixes an axis of the default grid of --model {args.model} "
            f"({' x '.join(grid)}): give every axis as --grid NAME=RANGE"
        )
    if both:
        raise ValueError(f"{both[0]} is both a --grid axis and a --set value; give one of them")
    if args.grid or args.model != "two_mass":
        if args.grid and args.section is not None:
            name, value = args.section
            if name in grid or name in fixed:
                option = "--grid" if name in grid else "--set"
                raise ValueError(f"--section {name}= and {option} {name}= both give {name}")
            fixed[name] = value
        stem, title = "_".join((args.model, *grid)), f"{args.model} over " + " x ".join(grid)
        return grid, fixed, stem, title
    from .api import PAPER_SECTION_T02, paper_axis

    name, value = args.section or ("T02", PAPER_SECTION_T02)
    swept = "T01" if name == "T02" else "T02"
    grid = {
        "v0": paper_axis("v0") if args.v0 is None else args.v0,
        swept: paper_axis(swept) if args.T0 is None else args.T0,
    }
    if name in fixed:
        raise ValueError(f"--set {name}= gives the section's fixed value: use --section {name}=")
    for axis, option in (("v0", "--v0"), (swept, "--T0")):
        if axis in fixed:
            raise ValueError(
                f"--set {axis}= fixes an axis of the section {name} = {value:g} (v0 x {swept}): "
                f"give it as {option} VALUE, or every axis as --grid NAME=RANGE"
            )
    fixed[name] = value
    return grid, fixed, f"section_{name}_{value:.12g}", f"section {name} = {value}"


def _check_output(path: Path) -> None:
    """Create the output directory and write a file there, or raise a ``ValueError``."""
    if path.exists() and not path.is_dir():
        raise ValueError(f"--output {str(path)!r} is not a directory")
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as e:
        raise ValueError(
            f"--output {str(path)!r}: cannot write there ({e.strerror or e})"
        ) from None


def main(argv: list[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        grid, fixed, stem, title = _layout(args)
    except ValueError as e:
        parser.error(str(e))
    devices = init_cpu_devices(args.cpu_devices)

    import stickslip_jax as ss

    from .io._files import atomic_write
    from .sweep import make_grid

    system = _model(args.model, 5 if args.blocks is None else args.blocks)
    unknown = [k for k in (*grid, *fixed) if k not in system.parameters()]
    if unknown:
        parser.error(
            f"unknown parameter(s) {unknown} of --model {args.model}; its parameters are "
            f"{', '.join(system.parameters())}"
        )
    try:  # the library's own checks, before anything is compiled
        make_grid(system, {**grid, **fixed})
        options = {
            "protocol": ss.Protocol(),
            "numerics": ss.Numerics(rtol=args.rtol, atol=args.atol, dtype=args.dtype),
            "execution": ss.Execution(chunk_size=args.chunk_size),
        }
        _check_output(args.output)
    except ValueError as e:
        parser.error(str(e))
    plot = not args.no_plot and len(grid) <= 2
    axes = ", ".join(f"{k} {v[0]:g}..{v[-1]:g} ({len(v)})" for k, v in grid.items())
    n_points = int(np.prod([len(v) for v in grid.values()]))
    print(
        f"stickslip_jax {ss.__version__}: {title}, {axes} = {n_points} points on "
        f"{devices} device(s)",
        flush=True,
    )
    start = time.perf_counter()
    ds = ss.classify_grid(system, **options, **grid, **fixed, progress=not args.no_progress)
    elapsed = time.perf_counter() - start
    nc = args.output / f"{stem}.nc"
    atomic_write(nc, ds.to_netcdf)  # an interrupted write keeps an earlier file whole
    print(f"wrote {nc}")
    if plot:
        import matplotlib

        matplotlib.use("Agg")
        from .plotting import plot_classification

        names = list(grid)
        shown = list(ds.oscillator.values[:_MAP_OSCILLATORS])
        result = plot_classification(
            ds, x=names[0], y=names[1] if len(names) > 1 else None, oscillators=shown
        )
        png = args.output / f"{stem}.png"
        atomic_write(
            png, lambda tmp: result.fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
        )
        more = ds.sizes["oscillator"] - len(shown)
        print(f"wrote {png}" + (f" (oscillators 1-{len(shown)}; all in {nc.name})" if more else ""))
    elif not args.no_plot:
        print(
            f"no map: it draws one or two swept axes, this grid has {len(grid)} "
            f"({', '.join(grid)}); --no-plot leaves it out without this note"
        )
    print(f"computed in {elapsed:.1f} s (including compilation)")
    print(summary(ds))
    return 0


if __name__ == "__main__":
    sys.exit(main())
