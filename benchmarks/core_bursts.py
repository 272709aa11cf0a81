"""Issue 13: is the two-device loss against OpenMP C the library's, or the cores'?

The section on both cores has varied between 0.93x and 1.19x the OpenMP C reference
from one run to the next (RESULTS.md, sections AH and AK). The library splits a pass's
points evenly between its devices (one queue per device, one program); OpenMP deals C's
points dynamically (``schedule(dynamic, 4)``). If one core is slowed for a while (by
another tenant of the host), the even split waits for it and the dynamic one does not.
This script measures that, with nothing set by hand in the library's calls:

- ``pairs``: the section (``classify_grid()``, 2040 points) in a fresh process on one
  XLA CPU device pinned to core 0, then one pinned to core 1 (alone), then both at the
  same time (side by side), then one process on both cores (the default, two devices);
  three steady calls each after a first call, ``--pair-rounds`` rounds. A core slower
  than the other for a while shows as alone or side-by-side times that differ.
- ``parity``: in one process, a plain ``classify_grid()`` and the OpenMP C reference on
  every core alternated ``--rounds`` times: the ratio per round, the ratio of the medians
  and of the minima (the quietest moment of each).

Usage::

    python benchmarks/core_bursts.py --json benchmarks/build/core_bursts.json
    python benchmarks/core_bursts.py --quick       # one pair round, 3 parity rounds
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import _common as C
import c_compare
import numpy as np

import stickslip_jax  # noqa: F401  (before JAX starts: one XLA CPU device per core)

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, time
import stickslip_jax as ss, jax
ss.classify_grid()
steady = []
for _ in range(3):
    t = time.perf_counter(); ss.classify_grid(); steady.append(time.perf_counter() - t)
print(json.dumps({"devices": jax.local_device_count(), "steady_s": steady}))
"""


def _start(core: int | None) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    command = [sys.executable, "-c", CHILD]
    if core is not None:  # one device on one core
        env["STICKSLIP_JAX_CPU_DEVICES"] = "1"
        command = ["taskset", "-c", str(core), *command]
    return subprocess.Popen(command, env=env, cwd=ROOT, stdout=subprocess.PIPE, text=True)


def _steady(proc: subprocess.Popen) -> list[float]:
    out, _ = proc.communicate()
    if proc.returncode:
        raise RuntimeError(f"child failed ({proc.returncode})")
    return json.loads(out.strip().splitlines()[-1])["steady_s"]


def part_pairs(rounds: int, out: dict) -> None:
    rows, raw = [], []
    for r in range(rounds):
        alone = [_steady(_start(core)) for core in (0, 1)]
        side = [_start(0), _start(1)]
        side = [_steady(p) for p in side]
        both = _steady(_start(None))
        entry = {"alone": alone, "side_by_side": side, "two_devices": both}
        raw.append(entry)
        med = {k: [float(np.median(v)) for v in entry[k]] for k in ("alone", "side_by_side")}
        two = float(np.median(both))
        rows.append([r + 1, *med["alone"], *med["side_by_side"], two, min(med["alone"]) / two])
        print(f"pair round {r + 1}/{rounds}: {entry}", flush=True)
    print("## one device per core, alone and side by side; two devices (medians of 3 calls)")
    print(
        C.table(
            ["round", "alone c0", "alone c1", "side c0", "side c1", "two devices", "speed-up"],
            rows,
        )
    )
    print("(speed-up: the faster core alone / two devices)")
    out["pairs"] = raw


def part_parity(rounds: int, out: dict) -> None:
    import stickslip_jax as ss

    exe_omp = c_compare.build(openmp=True)
    cores = C.usable_cores()
    ss.classify_grid()  # compiled (or read from the cache) before the rounds
    lib, omp = [], []
    for r in range(rounds):
        t = time.perf_counter()
        ss.classify_grid()
        lib.append(time.perf_counter() - t)
        omp.append(c_compare.run_c(exe_omp, "b_c_omp.txt", reps=1, threads=cores)["wall_s"])
        print(f"parity round {r + 1}/{rounds}: library {lib[-1]:.3f} s, C OpenMP {omp[-1]:.3f} s")
    ratios = np.divide(lib, omp)
    print(f"## the section on {cores} cores against OpenMP C, {rounds} rounds alternated")
    print(
        C.table(
            ["", "library [s]", "C OpenMP [s]", "ratio"],
            [
                ["median", np.median(lib), np.median(omp), np.median(lib) / np.median(omp)],
                ["minimum", min(lib), min(omp), min(lib) / min(omp)],
            ],
        )
    )
    quartiles = np.percentile(ratios, [0, 25, 50, 75, 100])
    print("per-round ratio (min, quartiles, max): " + ", ".join(f"{q:.3f}" for q in quartiles))
    out["parity"] = {"library_s": lib, "c_openmp_s": omp, "ratios": ratios.tolist()}


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--part", action="append", choices=["pairs", "parity"])
    parser.add_argument("--pair-rounds", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    if args.quick:
        args.pair_rounds, args.rounds = 1, 3
    parts = args.part or ["pairs", "parity"]
    info = C.machine_info(parts=parts, pair_rounds=args.pair_rounds, rounds=args.rounds)
    C.print_info(info)
    out: dict = {"info": info}
    if "pairs" in parts:
        part_pairs(args.pair_rounds, out)
    if "parity" in parts:
        part_parity(args.rounds, out)
    out["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average at the end: {out['load_average_end']}")
    C.save_json(args.json, out)


if __name__ == "__main__":
    main()
