"""``classify_grid()`` as a notebook or a script calls it, against the main job, and the
persistent compilation cache (issue 13), measured in one run.

Each measurement is a fresh subprocess that imports the package the way a notebook
does (``import stickslip_jax as ss; ss.classify_grid()``: the paper's section, 2040
points) and times the first call (compilation + run) and ``--steady`` steady calls:

- ``notebook``: nothing set by hand (the package asks JAX for one CPU device per core);
- ``main job``: as ``python -m stickslip_jax`` runs it (``--cpu-devices`` = the cores);
- ``one device``: ``STICKSLIP_JAX_CPU_DEVICES=off``, what a notebook got before;
- ``cold cache`` / ``warm cache``: the notebook's first call with an empty persistent
  compilation cache, then with the cache the cold run filled.

The variants alternate over ``--rounds`` rounds, so that they see the same machine load.
Reported: the median steady call per variant, its ratio to the main job's, and the first
call of the cold and warm caches. ``--json PATH`` writes everything.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common as C

ROOT = Path(__file__).resolve().parents[1]

CHILD = """
import json, sys, time
t0 = time.perf_counter()
if {main_job}:
    from stickslip_jax.__main__ import init_cpu_devices
    init_cpu_devices({cores})
import stickslip_jax as ss, jax
imported = time.perf_counter() - t0
grid = {grid}
t = time.perf_counter(); ds = ss.classify_grid(**grid); first = time.perf_counter() - t
steady = []
for _ in range({steady}):
    t = time.perf_counter(); ss.classify_grid(**grid); steady.append(time.perf_counter() - t)
print(json.dumps({{"devices": jax.local_device_count(), "import_s": imported,
    "first_s": first, "steady_s": steady, "points": int(ds.status.size)}}))
"""


def run(variant: str, *, cores: int, steady: int, grid: str, cache: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS",)}
    env["STICKSLIP_JAX_COMPILATION_CACHE"] = cache
    if variant == "one device":
        env["STICKSLIP_JAX_CPU_DEVICES"] = "off"
    code = CHILD.format(main_job=variant == "main job", cores=cores, grid=grid, steady=steady)
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True
    )
    if out.returncode:
        raise RuntimeError(f"{variant}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def median(xs):
    xs = sorted(xs)
    return xs[len(xs) // 2]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--steady", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="a small grid, 1 round")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    cores = C.usable_cores()
    grid = "{}"
    if args.quick:
        args.rounds, args.steady = 1, 1
        grid = "dict(v0=[0.5, 1.0, 1.5, 2.5], T01=[10.0, 30.0], T02=19.62)"
    info = C.machine_info()
    C.print_info(info)
    results: dict[str, list] = {"notebook": [], "main job": [], "one device": []}
    caches: dict[str, list] = {"cold cache": [], "warm cache": []}
    with tempfile.TemporaryDirectory() as shared:
        for r in range(args.rounds):
            for variant in results:
                res = run(variant, cores=cores, steady=args.steady, grid=grid, cache=shared)
                results[variant].append(res)
                times = ", ".join(f"{x:.2f}" for x in res["steady_s"])
                print(
                    f"round {r + 1}: {variant:10s} devices {res['devices']}, first "
                    f"{res['first_s']:.1f} s, steady {times} s",
                    flush=True,
                )
            fresh = tempfile.mkdtemp(dir=shared)
            for variant in caches:
                res = run("notebook", cores=cores, steady=1, grid=grid, cache=fresh)
                caches[variant].append(res)
                print(
                    f"round {r + 1}: {variant:10s} first {res['first_s']:.1f} s, "
                    f"steady {res['steady_s'][0]:.2f} s",
                    flush=True,
                )
    steady = {v: median([x for res in rs for x in res["steady_s"]]) for v, rs in results.items()}
    first = {v: median([res["first_s"] for res in rs]) for v, rs in caches.items()}
    cache_steady = median([res["steady_s"][0] for res in caches["cold cache"]])
    print()
    print(
        f"## classify_grid() on {results['notebook'][0]['points']} points, {cores} cores, "
        f"{args.rounds} round(s)"
    )
    print("| variant | devices | steady median [s] | ratio to the main job |")
    print("|---|---|---|---|")
    for v, rs in results.items():
        print(
            f"| {v} | {rs[0]['devices']} | {steady[v]:.3f} | {steady[v] / steady['main job']:.3f} |"
        )
    print()
    print("| first call in a fresh process | [s] | compile (first - steady) [s] |")
    print("|---|---|---|")
    for v in caches:
        print(f"| {v} | {first[v]:.1f} | {first[v] - cache_steady:.1f} |")
    print(f"load average at end: {os.getloadavg()}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(
            json.dumps(
                {
                    "info": info,
                    "runs": results,
                    "caches": caches,
                    "steady_median_s": steady,
                    "first_s": first,
                    "time": time.time(),
                },
                indent=1,
            )
        )
        print(f"results written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
