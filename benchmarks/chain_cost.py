"""Cost per point of ``classify_grid`` on a spring-block chain of n blocks.

``models.SpringBlockChain(n)`` (Burridge-Knopoff chain, default parameters: unit masses
and springs, velocity-weakening ``InverseVelocity(static=1, delta=3)`` friction, belt
``v0`` swept) for n = 1, 2, 5, 10, 20 blocks, full protocol (t = 0..120, window
60..120, twin test), float64 defaults. Per n: a grid of ``--points`` values of ``v0``
(default 64, evenly spaced in ``--v0-range``); the first call (compile + run), then the
median of ``--reps`` steady calls (default 3); compile time = first call - median.
Reported per n: compile and steady time, accepted steps per point (``n_steps``, both
solves), the cost per point, per point and block, and per accepted step, the status
counts and the share of points with a chaotic block.

For comparison, the paper's ``TwoMassBelt`` on a subset of its section with the same
number of points (8 values of v0 = 0.1, 0.6, ..., 3.6 x ``points / 8`` values of T01
spread over 0..50, T02 = 19.62).

Every local device is used, as in the main job: unless ``XLA_FLAGS`` already sets a
device count, the script sets ``--xla_force_host_platform_device_count=<cores>``
(``--devices N`` to choose; before JAX is imported).

Usage::

    python benchmarks/chain_cost.py --json benchmarks/build/chain_cost.json
    python benchmarks/chain_cost.py --blocks 1,2,5 --points 128
    python benchmarks/chain_cost.py --quick          # 8 points per n, 1 steady call (smoke)
"""

from __future__ import annotations

import argparse
import os

import _common as C
import numpy as np

BLOCKS = (1, 2, 5, 10, 20)


def measure(system, reps: int, **grid) -> dict:
    """First call and ``reps`` steady calls of ``classify_grid(system, **grid)``."""
    import stickslip_jax as ss

    def call():
        return ss.classify_grid(system, **grid)

    ds, first, first_cpu = C.timed(call)
    ds, t = C.repeat(call, reps)
    n = int(system.n)
    points = int(ds.n_steps.size)
    steps = ds.n_steps.values.astype(np.float64)
    status = np.bincount(ds.status.values.ravel().astype(int), minlength=5).tolist()
    chaotic = ds.chaotic.values.reshape(points, n).max(axis=1) if "chaotic" in ds else None
    median = t.median
    return {
        "system": type(system).__name__,
        "blocks": n,
        "points": points,
        "chunk_size": int(ds.attrs["chunk_size"]),
        "first_call_s": first,
        "first_call_cpu_s": first_cpu,
        "compile_s": first - median,
        "steady": t.as_dict(),
        "steady_median_s": median,
        "n_steps_mean": float(steps.mean()),
        "n_steps_max": float(steps.max()),
        "per_point_ms": 1e3 * median / points,
        "per_point_block_ms": 1e3 * median / points / n,
        "per_step_us": 1e6 * median / steps.sum(),
        "cpu_per_point_ms": 1e3 * t.median_cpu / points,
        "status_counts": status,
        "chaotic_fraction": None if chaotic is None else float(np.mean(chaotic)),
    }


def section_subset(points: int) -> dict:
    """A product subset of the paper's section with ``points`` points (8 x points/8)."""
    import stickslip_jax as ss

    v0 = ss.paper_axis("v0")[::5]
    k = max(1, points // v0.size)
    t01 = np.unique(np.round(np.linspace(0.0, 50.0, k + 2)[1:-1]))
    return {"v0": v0, "T01": t01, "T02": ss.PAPER_SECTION_T02}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument(
        "--blocks",
        type=lambda s: [int(x) for x in s.split(",")],
        default=list(BLOCKS),
        help="numbers of blocks (default 1,2,5,10,20)",
    )
    p.add_argument("--points", type=int, default=None, help="v0 values per n (default 64)")
    p.add_argument("--v0-range", type=float, nargs=2, default=(0.25, 2.0), metavar=("LO", "HI"))
    p.add_argument("--reps", type=int, default=None, help="steady calls (default 3)")
    p.add_argument("--devices", type=int, default=None, help="XLA host devices (default: cores)")
    p.add_argument("--no-paper", action="store_true", help="skip the TwoMassBelt comparison")
    p.add_argument("--quick", action="store_true", help="8 points per n, 1 steady call (smoke)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    points = args.points or (8 if args.quick else 64)
    reps = args.reps or (1 if args.quick else 3)
    flags = os.environ.get("XLA_FLAGS", "")
    if args.devices or "xla_force_host_platform_device_count" not in flags:
        flags = " ".join(
            f for f in flags.split() if "xla_force_host_platform_device_count" not in f
        )
        count = args.devices or C.usable_cores()
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()

    import jax

    from stickslip_jax import models

    v0 = np.round(np.linspace(*args.v0_range, points), 10)
    info = C.machine_info(
        benchmark="chain_cost",
        blocks=args.blocks,
        points_per_n=points,
        v0=f"{v0[0]:g}..{v0[-1]:g} ({points} values)",
        steady_calls=reps,
        xla_flags=os.environ.get("XLA_FLAGS", ""),
        local_devices=len(jax.local_devices()),
        protocol="t_end 120, t_transient 60 (defaults)",
        dtype="float64 (defaults: rtol = atol = 1e-8, band 1e-5)",
    )
    C.print_info(info)

    recs = []
    for n in args.blocks:
        rec = measure(models.SpringBlockChain(n), reps, v0=v0)
        recs.append(rec)
        print(
            f"  n = {n}: compile {rec['compile_s']:.1f} s, steady {rec['steady_median_s']:.2f} s, "
            f"{rec['n_steps_mean']:.0f} steps per point",
            flush=True,
        )
    paper = None
    if not args.no_paper:
        grid = section_subset(points)
        paper = measure(models.TwoMassBelt(), reps, **grid)
        paper["grid"] = {k: np.atleast_1d(v).tolist() for k, v in grid.items()}
        print(f"  TwoMassBelt: steady {paper['steady_median_s']:.2f} s", flush=True)

    def row(label, r):
        return [
            label,
            r["blocks"],
            r["points"],
            r["chunk_size"],
            r["compile_s"],
            r["steady_median_s"],
            r["n_steps_mean"],
            r["per_point_ms"],
            r["per_point_block_ms"],
            r["per_step_us"],
            r["cpu_per_point_ms"],
            r["status_counts"],
            "-" if r["chaotic_fraction"] is None else f"{r['chaotic_fraction']:.2f}",
        ]

    rows = [row(f"SpringBlockChain({r['blocks']})", r) for r in recs]
    if paper is not None:
        rows.append(row("TwoMassBelt (section subset)", paper))
    print()
    print(f"## classify_grid per point, median of {reps} steady call(s)")
    print(
        C.table(
            [
                "system",
                "blocks n",
                "points",
                "chunk",
                "compile [s]",
                "steady [s]",
                "steps / point",
                "ms / point",
                "ms / (point x block)",
                "us / step",
                "CPU ms / point",
                "status (ok, max_steps, nonfinite, escaped, error)",
                "chaotic share",
            ],
            rows,
        )
    )
    if len(recs) > 1:
        first = recs[0]
        print()
        print(
            C.table(
                [
                    "blocks n",
                    f"cost per point / n = {first['blocks']}",
                    f"cost per step / n = {first['blocks']}",
                    f"steps per point / n = {first['blocks']}",
                ],
                [
                    [
                        r["blocks"],
                        r["per_point_ms"] / first["per_point_ms"],
                        r["per_step_us"] / first["per_step_us"],
                        r["n_steps_mean"] / first["n_steps_mean"],
                    ]
                    for r in recs
                ],
            )
        )
    info["load_average_at_end"] = [round(x, 2) for x in os.getloadavg()]
    out = {"info": info, "chains": recs, "paper": paper}
    C.save_json(args.json, out)
    return out


if __name__ == "__main__":
    main()
