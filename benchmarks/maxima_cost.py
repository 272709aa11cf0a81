"""The cost of the ``"maxima"`` indicator (issue 16) on the paper's section.

``classify_grid()`` on the section (T02 = 19.62, v0 = 0.1..4.0 x T01 = 0..50: 2040
points, full protocol) with ``indicators=("twin",)`` (the default) and
``indicators=("twin", "maxima")`` (the orbit-diagram maxima folded into the nominal
solve, then the period test), side by side in one process: one compiling call each,
then ``--reps`` steady calls of each, alternated (A B A B ...) so that the load of the
shared machine falls on both alike. Reports the medians, their ratio, and checks that
every variable of the default run is bit for bit the same in the maxima run.

Every local device is used, as in the main job (``--xla_force_host_platform_device_count
=<cores>`` unless ``XLA_FLAGS`` sets a count).

Usage::

    python benchmarks/maxima_cost.py --json benchmarks/build/maxima_cost.json
    python benchmarks/maxima_cost.py --quick      # 8 x 8 grid, t_end 30 (smoke)
"""

from __future__ import annotations

import argparse
import os
import statistics

import _common as C
import numpy as np


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_force_host_platform_device_count" not in flags:
        count = C.usable_cores()
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()

    import jax

    import stickslip_jax as ss

    grid = {}
    if args.quick:
        grid = {
            "v0": np.linspace(0.5, 3.5, 8),
            "T01": np.linspace(0.0, 50.0, 8),
            "T02": 19.62,
            "t_end": 30.0,
            "t_transient": 15.0,
        }
    info = C.machine_info(
        benchmark="maxima_cost",
        grid="paper section (2040 points)" if not args.quick else "quick 8 x 8",
        steady_calls_each=args.reps,
        local_devices=len(jax.local_devices()),
        xla_flags=os.environ.get("XLA_FLAGS", ""),
    )
    C.print_info(info)
    runs = {"twin": ("twin",), "twin+maxima": ("twin", "maxima")}

    def call(name):
        return ss.classify_grid(indicators=runs[name], **grid)

    first, times, cpu, out = {}, {k: [] for k in runs}, {k: [] for k in runs}, {}
    for name in runs:
        out[name], first[name], _ = C.timed(lambda name=name: call(name))
    for _ in range(args.reps):
        for name in runs:
            out[name], w, c = C.timed(lambda name=name: call(name))
            times[name].append(w)
            cpu[name].append(c)
    base, new = out["twin"], out["twin+maxima"]
    same = all(
        np.array_equal(base[v].values, new[v].values, equal_nan=True) for v in base.data_vars
    )
    med = {k: statistics.median(v) for k, v in times.items()}
    med_cpu = {k: statistics.median(v) for k, v in cpu.items()}
    best = {k: min(v) for k, v in times.items()}
    ratio = med["twin+maxima"] / med["twin"]
    ratio_cpu = med_cpu["twin+maxima"] / med_cpu["twin"]
    ratio_best = best["twin+maxima"] / best["twin"]
    pairs = [b / a for a, b in zip(times["twin"], times["twin+maxima"], strict=True)]
    meanings = new.periodicity.attrs["flag_meanings"].split()
    counts = dict(
        zip(
            meanings,
            np.bincount(new.periodicity.values.ravel(), minlength=len(meanings)).tolist(),
            strict=True,
        )
    )
    print(
        C.table(
            [
                "indicators",
                "first call [s]",
                "steady runs [s]",
                "median [s]",
                "min [s]",
                "median CPU [s]",
            ],
            [
                [k, first[k], ", ".join(f"{t:.2f}" for t in times[k]), med[k], best[k], med_cpu[k]]
                for k in runs
            ],
        )
    )
    print(
        f"\nratio twin+maxima / twin: wall medians {ratio:.3f}, wall minima {ratio_best:.3f}, "
        f"CPU medians {ratio_cpu:.3f}; wall per pair: " + ", ".join(f"{r:.3f}" for r in pairs)
    )
    print(f"default variables bit for bit equal: {same}")
    print(f"max n_maxima {int(new.n_maxima.max())}, overflow {int(new.maxima_overflow.sum())}")
    print(f"periodicity counts (oscillator-points): {counts}")
    payload = {
        "info": info,
        "first_call_s": first,
        "steady_s": times,
        "median_s": med,
        "cpu_s": cpu,
        "ratio": ratio,
        "ratio_min": ratio_best,
        "ratio_cpu": ratio_cpu,
        "pair_ratios": pairs,
        "bitwise_equal_default_variables": same,
        "periodicity_counts": counts,
    }
    C.save_json(args.json, payload)
    return payload


if __name__ == "__main__":
    main()
