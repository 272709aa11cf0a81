"""Issue 13: more XLA CPU devices than cores, against a core slowed for a while.

The library gives each XLA CPU device an equal share of a pass's points (one queue per
device), so when one core runs slower for a while (RESULTS.md, section AL) the pass
waits for it, where OpenMP's dynamic schedule does not. With more devices than cores
(``STICKSLIP_JAX_CPU_DEVICES=4`` on 2 cores) the operating system runs several device
threads per core, and when a fast core's threads finish it takes over a waiting thread
of the slow core: a coarse dynamic deal with nothing changed in the library, paid for
by more queues' tails. This script measures whether that pays:

- one persistent child process per device count (``--devices 2,4``), each importing the
  package with ``STICKSLIP_JAX_CPU_DEVICES`` set and calling ``classify_grid()`` (the
  paper's section, 2040 points) twice before the rounds;
- ``--rounds`` rounds, each one steady call of every child and one run of the OpenMP C
  reference on every core (``benchmarks/c_reference``), in an order rotated from
  round to round, so that every device count meets the same moments of the host;
- per device count: the median and minimum call, the CPU time, the ratio to C per
  round; the ratio of every count to the first per round; whether their Datasets are
  the same bit for bit;
- ``--hog-core K``: a busy loop pinned to core ``K`` during the rounds (a core slowed
  in a way the operating system sees, unlike another tenant's).

Usage::

    python benchmarks/device_counts.py --rounds 15 --json benchmarks/build/device_counts.json
    python benchmarks/device_counts.py --quick      # 2 rounds: not a benchmark
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import _common as C
import c_compare
import numpy as np

import stickslip_jax  # noqa: F401  (before JAX starts: the parent's devices as a user's)

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import hashlib, json, sys, time
import numpy as np
import stickslip_jax as ss, jax
ss.classify_grid()
ds = ss.classify_grid()
digest = hashlib.sha256()
for name in sorted(ds.data_vars):
    digest.update(name.encode()); digest.update(np.ascontiguousarray(ds[name].values).tobytes())
print(json.dumps({"devices": jax.local_device_count(), "digest": digest.hexdigest()}), flush=True)
for line in sys.stdin:
    t, c = time.perf_counter(), time.process_time()
    ss.classify_grid()
    print(json.dumps({"wall": time.perf_counter() - t, "cpu": time.process_time() - c}), flush=True)
"""


def _child(devices: int) -> tuple[subprocess.Popen, dict]:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["STICKSLIP_JAX_CPU_DEVICES"] = str(devices)
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD],
        env=env,
        cwd=ROOT,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    return proc, json.loads(proc.stdout.readline())


def _call(proc: subprocess.Popen) -> dict:
    proc.stdin.write("go\n")
    proc.stdin.flush()
    return json.loads(proc.stdout.readline())


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--devices", default="2,4", help="device counts, comma-separated")
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--hog-core", type=int, default=None)
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    if args.quick:
        args.rounds = 2
    counts = [int(x) for x in args.devices.split(",")]
    info = C.machine_info(devices=counts, rounds=args.rounds, hog_core=args.hog_core)
    C.print_info(info)
    exe = c_compare.build(openmp=True)
    cores = C.usable_cores()
    children = {n: _child(n) for n in counts}
    for n, (_, ready) in children.items():
        print(f"child with {n} devices: {ready['devices']} devices, results {ready['digest'][:16]}")
    hog = None
    if args.hog_core is not None:
        busy = [sys.executable, "-c", "while True: pass"]
        hog = subprocess.Popen(["taskset", "-c", str(args.hog_core), *busy])
    order: list = [*counts, "C"]
    wall: dict = {k: [] for k in order}
    cpu: dict = {n: [] for n in counts}
    try:
        for r in range(args.rounds):
            for k in order[r % len(order) :] + order[: r % len(order)]:
                if k == "C":
                    wall["C"].append(
                        c_compare.run_c(exe, "b_c_omp.txt", reps=1, threads=cores)["wall_s"]
                    )
                else:
                    out = _call(children[k][0])
                    wall[k].append(out["wall"])
                    cpu[k].append(out["cpu"])
            cells = ", ".join(f"{k}: {wall[k][-1]:.3f} s" for k in order)
            print(f"round {r + 1}/{args.rounds}: {cells}, load {os.getloadavg()[0]:.2f}")
    finally:
        if hog is not None:
            hog.kill()
        for proc, _ in children.values():
            proc.stdin.close()
            proc.wait()
    c = np.asarray(wall["C"])
    rows = []
    for n in counts:
        a = np.asarray(wall[n])
        q = np.percentile(a / c, [0, 25, 50, 75])
        rows.append([f"{n} devices", np.median(a), a.min(), np.median(cpu[n]), *q])
    rows.append(["C OpenMP", np.median(c), c.min(), float("nan"), 1, 1, 1, 1])
    print(f"\n## the section, {args.rounds} rounds alternated with OpenMP C on {cores} cores")
    headers = ["", "median [s]", "min [s]", "CPU [s]", "/C min", "/C q1", "/C median", "/C q3"]
    print(C.table(headers, rows))
    first = np.asarray(wall[counts[0]])
    for n in counts[1:]:
        ratio = np.asarray(wall[n]) / first
        q = np.percentile(ratio, [25, 50, 75])
        print(
            f"{n} against {counts[0]} devices per round: median {q[1]:.3f} "
            f"(quartiles {q[0]:.3f}, {q[2]:.3f})"
        )
    digests = {children[n][1]["digest"] for n in counts}
    print("Datasets bit for bit the same:", len(digests) == 1)
    payload = {
        "info": info,
        "wall_s": {str(k): v for k, v in wall.items()},
        "cpu_s": {str(k): v for k, v in cpu.items()},
        "same_results": len(digests) == 1,
        "load_average_end": [round(x, 2) for x in os.getloadavg()],
    }
    C.save_json(args.json, payload)


if __name__ == "__main__":
    main()
