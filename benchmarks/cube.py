"""Benchmark of issue 7: the 104,040-point cube with a store and the progress bar.

The cube v0 x T01 x T02 = 40 x 51 x 51 (v0 = 0.1..4.0 step 0.1, T0i = 0..50 step 1),
full protocol (t = 0..120, window 60..120), float64 defaults, streamed chunk by chunk
to a store (one netCDF file per chunk) with ``progress=True``; every local JAX device
is used (``--devices N`` forces N host devices on the CPU).

A warm-up call (one chunk of the same shape, t_end = 1) compiles first, so the timed
sweep is steady state. Recorded: points computed, wall and CPU time (all threads; on a
loaded machine points per CPU-second is the steadier figure), points per second, peak
RSS of the process (``VmHWM``; the issue's limit is 4 GB), store size, points per
status, and the extrapolation ``104040 / rate`` to the full cube.

The full cube takes hours on a few CPU cores; ``--stride SV S1 S2`` runs the sub-cube
``v0[::SV] x T01[::S1] x T02[::S2]`` (spread over the whole cube, so its mix of cheap
and expensive points is representative) and extrapolates. A second run with the same
arguments resumes from the store (``--fresh`` deletes it first) and computes nothing,
which is itself a check of resume.

Usage::

    python benchmarks/cube.py                              # the full cube (hours)
    python benchmarks/cube.py --stride 4 10 10 --fresh     # 10 x 6 x 6 = 360 points
    python benchmarks/cube.py --stride 4 10 10 --devices 2 --fresh
    python benchmarks/cube.py --json benchmarks/build/cube.json
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time
from pathlib import Path

import _common as C

FULL_POINTS = 40 * 51 * 51


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--stride", type=int, nargs=3, default=(1, 1, 1), metavar=("SV", "S1", "S2"))
    p.add_argument("--chunk-size", type=int, default=128, help="points per chunk (default 128)")
    p.add_argument("--devices", type=int, default=None, help="force N host (CPU) devices")
    p.add_argument("--store", type=Path, default=None, help="store directory")
    p.add_argument("--fresh", action="store_true", help="delete the store first")
    p.add_argument("--no-progress", action="store_true")
    p.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    return p.parse_args(argv)


def main(argv=None) -> dict:
    args = parse_args(argv)
    if args.devices:
        os.environ["XLA_FLAGS"] = (
            os.environ.get("XLA_FLAGS", "")
            + f" --xla_force_host_platform_device_count={args.devices}"
        ).strip()
    import jax
    import numpy as np

    import stickslip_jax as ss

    sv, s1, s2 = args.stride
    v0 = ss.paper_axis("v0")[::sv]
    T01 = ss.paper_axis("T01")[::s1]
    T02 = ss.paper_axis("T02")[::s2]
    n = len(v0) * len(T01) * len(T02)
    name = "cube" if (sv, s1, s2) == (1, 1, 1) else f"cube_{sv}_{s1}_{s2}"
    store = args.store or C.BUILD / f"{name}_store"
    if args.fresh and store.exists():
        shutil.rmtree(store)
    info = C.machine_info(
        benchmark="cube",
        grid=f"v0 {len(v0)} x T01 {len(T01)} x T02 {len(T02)} = {n} points",
        chunk_size=args.chunk_size,
        local_devices=len(jax.local_devices()),
        store=str(store),
    )
    C.print_info(info)

    # Warm-up: one chunk of the same shape per device at t_end = 1 compiles the solver
    # on every device (t_end and the parameter values are traced, so the sweep below
    # reuses it).
    chunk = min(args.chunk_size, n)
    w0 = time.perf_counter()
    ss.classify_grid(
        v0=np.linspace(0.5, 3.5, chunk * len(jax.local_devices())),
        T01=30.0,
        T02=19.62,
        t_end=1.0,
        t_transient=0.5,
        chunk_size=chunk,
    )
    compile_s = time.perf_counter() - w0

    before = ss.store_status(store).points_done if (store / "manifest.json").exists() else 0
    rss0 = C.peak_rss_mib()
    w0, c0 = time.perf_counter(), time.process_time()
    ds = ss.classify_grid(
        v0=v0,
        T01=T01,
        T02=T02,
        chunk_size=args.chunk_size,
        store=store,
        progress=not args.no_progress,
    )
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    computed = n - before
    status = ss.store_status(store)
    size = sum(p.stat().st_size for p in store.iterdir())
    rate = computed / wall if computed else float("nan")
    figures = {
        "points": n,
        "points_computed": computed,
        "warm_up_compile_s": compile_s,
        "chunks": status.n_chunks,
        "wall_s": wall,
        "cpu_s": cpu,
        "points_per_s": rate,
        "points_per_cpu_s": computed / cpu if computed else float("nan"),
        "peak_rss_mib": C.peak_rss_mib(),
        "peak_rss_mib_before_sweep": rss0,
        "store_bytes": size,
        "store_bytes_per_point": size / n,
        "status_counts": status.status_counts,
        "mean_n_steps": float(np.mean(ds.n_steps.values)),
        "full_cube_hours_at_this_rate": FULL_POINTS / rate / 3600 if computed else float("nan"),
    }
    print()
    print("## results")
    for k, v in figures.items():
        print(f"- {k}: {v}")
    C.save_json(args.json, {"info": info, "figures": figures})
    return figures


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
