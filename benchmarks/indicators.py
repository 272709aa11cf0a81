"""Benchmark of issue 6: the cost of each chaos indicator and how the indicators agree.

1. **Cost.** ``classify_grid`` on a modest grid (default 48 points of the section
   T02 = 19.62: v0 = 0.5 .. 4.0 step 0.5 x T01 = 0 .. 50 step 10) with each indicator
   selection; the first call (compile + run) is a warm-up, then the median of
   ``--reps`` runs. Every selection includes the nominal solve (amplitudes, stick
   statistics), which the twin test needs too; ratios are to ``("twin",)``, the default.
2. **Agreement.** All four indicators on coarse versions of the paper's two sections
   (T02 = 19.62 over v0 x T01 and T01 = 29.43 over v0 x T02; default v0 = 0.1 .. 4.0
   step 0.3, T0i = 0 .. 50 step 5, 154 points each), tabulated by
   :func:`stickslip_jax.indicator_agreement` (Lyapunov threshold 0.01 s-1, 0-1 test
   threshold K > 0.5, twin and orbit tests D_i, O_i > alpha = 1/3; chaotic = either
   oscillator). The Datasets are written to ``benchmarks/build/indicators_*.nc``.

Usage::

    python benchmarks/indicators.py                 # cost + both sections
    python benchmarks/indicators.py --quick         # smoke run (tiny grids, 1 rep)
    python benchmarks/indicators.py --only cost --reps 5
    python benchmarks/indicators.py --md benchmarks/indicators_results.md
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import time
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import diffrax  # noqa: E402
import numpy as np  # noqa: E402

import stickslip_jax as ss  # noqa: E402

HERE = Path(__file__).resolve().parent
BUILD = HERE / "build"


def machine() -> list[str]:
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:
        cores = os.cpu_count() or 1
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=HERE.parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=HERE.parent,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        commit += " (+ uncommitted changes)" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    return [
        f"machine: {cpu}, {cores} usable cores, JAX backend {jax.default_backend()}",
        f"commit: {commit}",
        f"versions: jax {jax.__version__}, diffrax {diffrax.__version__}, "
        f"equinox {__import__('equinox').__version__}, stickslip_jax {ss.__version__}",
    ]


SELECTIONS: dict[str, tuple] = {
    "twin (default)": ("twin",),
    "twin + orbit": ("twin", "orbit"),
    "lyapunov (300 s)": ("lyapunov",),
    "lyapunov (300 s, tol 1e-8)": (ss.LyapunovExponent(rtol=1e-8, atol=1e-8),),
    "lyapunov (60 s window)": (ss.LyapunovExponent(time=120.0),),
    "zero_one (500 x 2 s)": ("zero_one",),
    "all four": ("twin", "lyapunov", "orbit", "zero_one"),
}


def cost(v0, t01, reps: int) -> list[str]:
    n = v0.size * t01.size
    grid = {"v0": v0, "T01": t01, "T02": 19.62}
    lines = [
        f"Cost on {n} points (T02 = 19.62, v0 = {v0[0]:g}..{v0[-1]:g} x T01 = "
        f"{t01[0]:g}..{t01[-1]:g}), float64, one chunk; warm-up (compile + run) of every "
        f"selection, then {reps} rounds over all selections (interleaved, so that a "
        "varying machine load hits them alike); median per selection",
        "",
        "| indicators | warm-up [s] | median run [s] | ms / point | ratio to twin |",
        "|---|---:|---:|---:|---:|",
    ]
    warm = {}
    for label, sel in SELECTIONS.items():
        t = time.perf_counter()
        ss.classify_grid(**grid, indicators=sel)
        warm[label] = time.perf_counter() - t
    runs: dict[str, list[float]] = {label: [] for label in SELECTIONS}
    for _ in range(reps):
        for label, sel in SELECTIONS.items():
            t = time.perf_counter()
            ss.classify_grid(**grid, indicators=sel)
            runs[label].append(time.perf_counter() - t)
    base = statistics.median(runs["twin (default)"])
    for label in SELECTIONS:
        med = statistics.median(runs[label])
        lines.append(
            f"| {label} | {warm[label]:.1f} | {med:.2f} | {1e3 * med / n:.1f} | {med / base:.2f} |"
        )
    print("\n".join(lines), flush=True)
    return lines


def section(name: str, grid: dict) -> list[str]:
    t = time.perf_counter()
    ds = ss.classify_grid(**grid, indicators=("twin", "lyapunov", "orbit", "zero_one"))
    elapsed = time.perf_counter() - t
    BUILD.mkdir(exist_ok=True)
    ds.to_netcdf(BUILD / f"indicators_{name}.nc")
    agr = ss.indicator_agreement(ds)
    desc = ", ".join(
        f"{k} = {np.min(v):g}..{np.max(v):g} ({np.size(v)})" if np.ndim(v) else f"{k} = {v:g}"
        for k, v in grid.items()
    )
    lines = [f"Section {desc}: {ds.status.size} points, {elapsed:.0f} s (compile + run)", ""]
    lines += ["```", agr.table(), "```"]
    print("\n".join(lines), flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="tiny grids, 1 rep (smoke run)")
    ap.add_argument("--only", choices=("cost", "sections"), default=None)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--md", type=Path, default=None, help="also write the tables here")
    a = ap.parse_args()
    head = machine()
    print("\n".join(head), flush=True)
    out = [*head, ""]
    if a.quick:
        cv0, ct01, reps = np.array([1.0, 2.5]), np.array([10.0, 30.0]), 1
        v0 = np.array([1.0, 2.5])
        t0 = np.array([10.0, 30.0])
    else:
        cv0, ct01, reps = np.arange(1, 9) * 0.5, np.arange(0.0, 51.0, 10.0), a.reps
        v0 = np.round(np.arange(0.1, 4.01, 0.3), 10)
        t0 = np.arange(0.0, 51.0, 5.0)
    if a.only in (None, "cost"):
        out += [*cost(cv0, ct01, reps), ""]
    if a.only in (None, "sections"):
        out += [*section("T02_19.62", {"v0": v0, "T01": t0, "T02": 19.62}), ""]
        out += [*section("T01_29.43", {"v0": v0, "T01": 29.43, "T02": t0}), ""]
    if a.md is not None:
        a.md.write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
