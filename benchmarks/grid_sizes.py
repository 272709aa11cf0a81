"""A notebook's exploration: grids of growing sizes in one process, two commits side by side.

A user refining a section calls ``classify_grid`` on one grid after another, each a
little larger. The compiled programs' shapes follow the chunk size (the lanes) and the
queue's length, so a grid of a new size may compile the sweep again (about 8 s on this
machine) although it runs in a fraction of a second. This script runs the same sequence
of grids (the paper's section, T02 = 19.62, full protocol; ``--grids notebook``, the
default: from 40 to 480 points; ``--grids small``: single points and grids of 2 to 16
points, as a user probes a few parameter values) in one fresh process per commit,
JAX's persistent compilation cache off (``--cache off``, the default: grid sizes not
seen before, as on a new machine) or on, and reports per grid:
the wall time of the call, the backend compilations and traces it caused (JAX's
``/jax/core/compile/*`` events), the chunk size, and whether the two commits' Datasets
agree bit for bit (``amplitude``, ``chaotic``, ``n_steps``, ``status``).

The commits are checked out as worktrees by ``ab_commits.prepare`` (``WORKTREE``: the
repository as it is). ``--rounds N`` alternates A and B N times.

Usage::

    python benchmarks/grid_sizes.py --a HEAD~1 --b HEAD --rounds 2 \\
        --json benchmarks/build/grid_sizes.json
    python benchmarks/grid_sizes.py --grids small --a HEAD~1 --b HEAD --rounds 2
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _common as C
import numpy as np
from ab_commits import WORKTREE, prepare

#: (belt speeds, T01 values) of the grids, in the order a user might try them.
GRID_SETS = {
    "notebook": [
        (10, 4),
        (11, 4),
        (12, 4),
        (15, 4),
        (20, 5),
        (24, 5),
        (20, 8),
        (34, 6),
        (40, 10),
        (40, 12),
    ],
    "small": [(1, 1), (2, 1), (3, 1), (5, 1), (4, 2), (3, 3), (6, 2), (8, 2)],
}
SAVED = ("amplitude", "chaotic", "n_steps", "status")


def child(save: str, grids: list) -> None:
    from jax._src import monitoring

    import stickslip_jax as ss

    events: collections.Counter = collections.Counter()
    monitoring.register_event_duration_secs_listener(lambda e, d, **k: events.update([e]))
    rows, arrays = [], {}
    for i, (nv, nt) in enumerate(grids):
        events.clear()
        t = time.perf_counter()
        ds = ss.classify_grid(
            v0=np.linspace(0.1, 4.0, nv), T01=np.linspace(0.0, 50.0, nt), T02=19.62
        )
        wall = time.perf_counter() - t
        rows.append(
            {
                "points": nv * nt,
                "wall_s": wall,
                "backend_compiles": events["/jax/core/compile/backend_compile_duration"],
                "traces": events["/jax/core/compile/jaxpr_trace_duration"],
                "chunk_size": int(ds.attrs["chunk_size"]),
            }
        )
        for k in SAVED:
            arrays[f"{i}_{k}"] = ds[k].values
    np.savez(save, **arrays)
    print(json.dumps({"package": ss.__file__, "rows": rows}))


def run(checkout: dict, save: Path, cache: str, grids: str) -> dict:
    env = {**os.environ, "PYTHONPATH": checkout["path"]}
    if cache == "off":
        env["STICKSLIP_JAX_COMPILATION_CACHE"] = "off"
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(save), "--grids", grids]
    proc = subprocess.run(cmd, cwd=checkout["path"], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"{checkout['rev']} failed (exit {proc.returncode})")
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    expected = str(Path(checkout["path"]) / "stickslip_jax")
    if not rec["package"].startswith(expected):
        raise SystemExit(f"imported {rec['package']}, expected {expected}")
    return rec


def same(path_a: Path, path_b: Path, n: int) -> list[bool]:
    a, b = np.load(path_a), np.load(path_b)
    return [
        all(np.array_equal(a[f"{i}_{k}"], b[f"{i}_{k}"], equal_nan=True) for k in SAVED)
        for i in range(n)
    ]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--child", metavar="SAVE", help=argparse.SUPPRESS)
    p.add_argument("--a", default="HEAD")
    p.add_argument("--b", default=WORKTREE)
    p.add_argument("--rounds", type=int, default=1)
    p.add_argument("--cache", choices=("on", "off"), default="off")
    p.add_argument("--grids", choices=tuple(GRID_SETS), default="notebook")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.child:
        child(args.child, GRID_SETS[args.grids])
        return 0
    grids = GRID_SETS[args.grids]
    info = C.machine_info(load_before=os.getloadavg())
    C.print_info(info)
    checkouts = [prepare(args.a), prepare(args.b)]
    runs: dict[str, list] = {"A": [], "B": []}
    agree = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            saves = {}
            for name, checkout in zip(("A", "B"), checkouts, strict=True):
                saves[name] = Path(tmp) / f"{name}{r}.npz"
                runs[name].append(run(checkout, saves[name], args.cache, args.grids))
            agree.append(same(saves["A"], saves["B"], len(grids)))
    info["load_after"] = os.getloadavg()
    for name, checkout in zip(("A", "B"), checkouts, strict=True):
        print(f"{name}: {checkout['commit'][:12]} {checkout['subject']}")
    rows = []
    for i, (nv, nt) in enumerate(grids):
        row = [nv * nt]
        for name in ("A", "B"):
            walls = [rec["rows"][i]["wall_s"] for rec in runs[name]]
            first = runs[name][0]["rows"][i]
            row += [float(np.median(walls)), first["backend_compiles"], first["chunk_size"]]
        row.append(all(a[i] for a in agree))
        rows.append(row)
    headers = ["points", "A wall [s]", "A compiles", "A chunk", "B wall [s]", "B compiles"]
    print(C.table([*headers, "B chunk", "same results"], rows))
    totals = {n: [sum(x["wall_s"] for x in rec["rows"]) for rec in runs[n]] for n in runs}
    print(f"sequence total [s]: A {totals['A']}, B {totals['B']}; load {info['load_after']}")
    C.save_json(
        args.json,
        {
            "info": info,
            "grids": args.grids,
            "checkouts": checkouts,
            "runs": runs,
            "agree": agree,
            "totals": totals,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
