"""Issue 13: what one lane-step of a solve costs, taken apart (no library change).

Parts (``--part``, default all):

- ``steps``: the accepted and rejected steps of the nominal and the twin solve at four
  points of the paper's section (T02 = 19.62; diffrax's step statistics, one solve
  each): a rejected step costs as much as an accepted one.
- ``solves``: ``jit(vmap(solve_copies))`` over ``--lanes`` identical lanes at the
  regular point v0 = 2.5, T01 = 30 (full protocol, float64, default tolerances, one XLA
  CPU device: the first), one solve of the whole horizon: the nominal solve (one copy)
  with no monitor and with the window monitor, the twin solve (two copies, the second
  1e-3 away) with no monitor and with the divergence monitor. Reported per lane and per
  step tried (and per accepted step); the variants alternate in ``--rounds`` rounds.
- ``bare``: the library's straight-line Tsit5 step alone (``numerics._rk``), fixed
  step 0.03 in a ``fori_loop`` of 4000 steps on the same lanes, one and two copies,
  with and without the sticking projection: the cost of the stages without diffrax's
  adaptive loop.
- ``scaling``: the section (``classify_grid()``, 2040 points) one core against one
  core and both against both, alternated in ``--scaling-rounds`` rounds: the library on
  one XLA device pinned to one core (``taskset -c 0``, a fresh process, 3 steady calls)
  and on the default devices, one per core (a fresh process); the C reference on one
  core and with OpenMP on every core (``c_compare.py``'s builds).
- ``ops``: one elementwise operation in a ``fori_loop`` on ``--lanes`` values (multiply,
  divide, square root, ``x ** -0.2`` as diffrax's step-size controller computes it,
  and ``exp(-0.2 log x)``), per element and iteration (loop overhead included).

The parts ``solves``, ``bare`` and ``ops`` are meant to run on one core (``taskset -c
0``): XLA's CPU runtime otherwise hands the small kernels of one device between the
cores, which made them slower and noisier here (benchmarks/RESULTS.md, section U).

Usage::

    taskset -c 0 python benchmarks/lane_step_cost.py --part steps --part solves \\
        --part bare --part ops --json benchmarks/build/lane_step_cost_1core.json
    python benchmarks/lane_step_cost.py --part scaling \\
        --json benchmarks/build/lane_step_scaling.json
    python benchmarks/lane_step_cost.py --quick     # a smoke run, 16 lanes, 2 rounds
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("STICKSLIP_JAX_COMPILATION_CACHE", "off")

import _common as C
import numpy as np

import stickslip_jax  # noqa: F401  (before JAX starts: one XLA CPU device per core)

POINT = {"v0": 2.5, "T01": 30.0, "T02": 19.62}
STEPS_POINTS = [(2.5, 30.0), (1.0, 10.0), (0.5, 20.0), (3.5, 45.0)]
BARE_STEPS = 4000


def _values(n: int, point: dict):
    """``n`` lanes of ``point`` as ``classify_grid`` passes them to a chunk."""
    import profile_step

    from stickslip_jax.sweep import chunk_values

    return chunk_values(profile_step.points(n, point), 0, n, n, np.dtype("float64"))


def _time_call(fn, arg) -> float:
    """Seconds of one call of ``fn(arg)``, to completion."""
    import jax

    t = time.perf_counter()
    jax.block_until_ready(fn(arg))
    return time.perf_counter() - t


def _median_time(fn, arg, rounds: int) -> float:
    """Median of ``rounds`` calls of ``fn(arg)`` after one call that compiles it."""
    _time_call(fn, arg)
    return statistics.median(_time_call(fn, arg) for _ in range(rounds))


def part_steps(context) -> list[dict]:
    import profile_step

    rows = []
    for v0, t01 in STEPS_POINTS:
        point = {"v0": v0, "T01": t01, "T02": 19.62}
        both = profile_step.solve_statistics(*context, point=point)
        for name, st in zip(("nominal", "twin"), both, strict=True):
            rows.append({"v0": v0, "T01": t01, "solve": name, **st})
    return rows


def _solve_fn(variant: str, template, protocol, numerics):
    import jax.numpy as jnp

    from stickslip_jax.indicators import nominal_start
    from stickslip_jax.models import with_parameters
    from stickslip_jax.monitors import DivergenceMonitor, WindowMonitor
    from stickslip_jax.numerics import NullMonitor, solve_copies

    copies, monitor = {
        "nominal, no monitor": (1, NullMonitor()),
        "nominal, window monitor": (1, WindowMonitor()),
        "twin, no monitor": (2, NullMonitor()),
        "twin, divergence monitor": (2, DivergenceMonitor()),
    }[variant]

    def one(v):
        q0, args = nominal_start(with_parameters(template, v), protocol, numerics)
        if copies == 2:
            q0 = jnp.concatenate([q0, q0 + 1e-3])
        out = solve_copies(
            q0,
            args,
            solver=numerics.solver,
            monitor=monitor,
            rtol=numerics.rtol,
            atol=numerics.atol,
            max_steps=numerics.max_steps,
        )
        return out.num_accepted_steps, out.y["q"]

    return one


def _statistics(one, v) -> dict[str, int]:
    """diffrax's step statistics of ``one(v)`` for one lane (eager)."""
    (only,) = C.diffrax_statistics(lambda: one(v))
    return only


def part_solves(context, lanes: int, rounds: int) -> list[dict]:
    import jax
    import jax.tree_util as jtu

    _, (template, protocol, numerics) = context
    vals = jax.device_put(_values(lanes, POINT), jax.local_devices()[0])
    variants = [
        "nominal, no monitor",
        "nominal, window monitor",
        "twin, no monitor",
        "twin, divergence monitor",
    ]
    ones = {v: _solve_fn(v, template, protocol, numerics) for v in variants}
    fns = {v: jax.jit(jax.vmap(one)) for v, one in ones.items()}
    first = jtu.tree_map(lambda a: a[0], vals)
    stats = {v: _statistics(one, first) for v, one in ones.items()}
    times: dict[str, list[float]] = {v: [] for v in variants}
    for v in variants:
        _time_call(fns[v], vals)  # compile
    for _ in range(rounds):
        for v in variants:
            times[v].append(_time_call(fns[v], vals))
    rows = []
    for v in variants:
        st = stats[v]
        t = statistics.median(times[v])
        rows.append(
            {
                "variant": v,
                "lanes": lanes,
                "median_s": t,
                "steps_tried": st["num_steps"],
                "steps_accepted": st["num_accepted_steps"],
                "ns_per_lane_step_tried": t / (lanes * st["num_steps"]) * 1e9,
                "ns_per_lane_step_accepted": t / (lanes * st["num_accepted_steps"]) * 1e9,
            }
        )
    return rows


def part_bare(context, lanes: int, rounds: int) -> list[dict]:
    import diffrax
    import jax
    import jax.numpy as jnp

    from stickslip_jax.indicators import nominal_start
    from stickslip_jax.models import with_parameters
    from stickslip_jax.numerics._field import project, project_initial, vector_field
    from stickslip_jax.numerics._rk import _FrozenFlagsTerm, _straight_line_step

    _, (template, protocol, numerics) = context
    solver = numerics.solver
    vals = jax.device_put(_values(lanes, POINT), jax.local_devices()[0])

    def make(copies: int, projected: bool):
        def one(v):
            q0, args = nominal_start(with_parameters(template, v), protocol, numerics)
            if copies == 2:
                q0 = jnp.concatenate([q0, q0 + 1e-3])
            zero = jnp.zeros((), q0.dtype)
            stuck = jnp.zeros((copies, q0.shape[1] // 2), q0.dtype)
            y = project_initial(args, zero, {"q": q0, "stuck": stuck})
            term = _FrozenFlagsTerm(diffrax.ODETerm(vector_field), y["stuck"])
            state = solver.init(term, zero, zero + 1, y["q"], args)
            h = jnp.asarray(0.03, q0.dtype)

            def body(i, carry):
                t, q, stuck, state = carry
                term = _FrozenFlagsTerm(diffrax.ODETerm(vector_field), stuck)
                q1, err, _, state, _ = _straight_line_step(
                    solver, term, t, t + h, q, args, state, False
                )
                if projected:
                    y1 = project(args, t + h, {"q": q, "stuck": stuck}, {"q": q1, "stuck": stuck})
                    q1, stuck = y1["q"], y1["stuck"]
                return t + h, q1 + 0 * jnp.sum(err), stuck, state

            return jax.lax.fori_loop(0, BARE_STEPS, body, (zero, y["q"], y["stuck"], state))[1]

        return jax.jit(jax.vmap(one))

    rows = []
    for copies in (1, 2):
        for projected in (False, True):
            t = _median_time(make(copies, projected), vals, rounds)
            rows.append(
                {
                    "copies": copies,
                    "projection": projected,
                    "ns_per_lane_step": t / (lanes * BARE_STEPS) * 1e9,
                }
            )
    return rows


def part_ops(lanes: int, rounds: int) -> list[dict]:
    import jax
    import jax.numpy as jnp

    iters = 4000
    ops = {
        "x * 0.999": lambda x: x * 0.999,
        "1 / x": lambda x: 1.0 / x,
        "sqrt(x)": jnp.sqrt,
        "x ** -0.2": lambda x: x**-0.2,
        "exp(-0.2 log x)": lambda x: jnp.exp(-0.2 * jnp.log(x)),
    }
    x = jax.device_put(jnp.linspace(0.5, 2.0, lanes), jax.local_devices()[0])
    rows = []
    for name, op in ops.items():

        def loop(x, op=op):
            return jax.lax.fori_loop(0, iters, lambda i, x: 0.5 * (x + op(x)) + 0.3, x)

        t = _median_time(jax.jit(loop), x, rounds)
        rows.append({"op": name, "ns_per_element": t / (lanes * iters) * 1e9})
    return rows


_CHILD = """
import json, os, sys, time
os.environ.setdefault("STICKSLIP_JAX_COMPILATION_CACHE", "off")
import stickslip_jax as ss
import jax
ss.classify_grid()
walls, cpus = [], []
for _ in range(3):
    w, c = time.perf_counter(), time.process_time()
    ss.classify_grid()
    walls.append(time.perf_counter() - w)
    cpus.append(time.process_time() - c)
print(json.dumps({"devices": jax.local_device_count(), "wall_s": walls, "cpu_s": cpus}))
"""


def _library_run(pinned: bool) -> dict:
    import json
    import subprocess
    import sys

    cmd = [sys.executable, "-c", _CHILD]
    if pinned:
        cmd = ["taskset", "-c", "0", *cmd]
    out = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def part_scaling(rounds: int) -> dict:
    import c_compare

    exe, exe_omp = c_compare.build(), c_compare.build(openmp=True)
    runs: dict[str, list[float]] = {
        k: [] for k in ("lib 1 core", "lib all devices", "C 1", "C omp")
    }
    cpus: dict[str, list[float]] = {k: [] for k in runs}
    for r in range(rounds):
        for key, pinned in (("lib 1 core", True), ("lib all devices", False)):
            res = _library_run(pinned)
            runs[key] += res["wall_s"]
            cpus[key] += res["cpu_s"]
        c1 = c_compare.run_c(exe, "l_c_section.txt", reps=1)
        comp = c_compare.run_c(exe_omp, "l_c_section_omp.txt", reps=1, threads=C.usable_cores())
        runs["C 1"].append(c1["wall_s"])
        cpus["C 1"].append(c1["cpu_s"])
        runs["C omp"].append(comp["wall_s"])
        cpus["C omp"].append(comp["cpu_s"])
        print(f"round {r + 1}/{rounds}: " + ", ".join(f"{k} {v[-1]:.3f}" for k, v in runs.items()))
    med = {k: statistics.median(v) for k, v in runs.items()}
    return {
        "wall_s": runs,
        "cpu_s": cpus,
        "median_wall_s": med,
        "library_speedup_all_devices": med["lib 1 core"] / med["lib all devices"],
        "c_speedup_openmp": med["C 1"] / med["C omp"],
        "library_1_core_over_c_1_core": med["lib 1 core"] / med["C 1"],
        "library_all_devices_over_c_openmp": med["lib all devices"] / med["C omp"],
    }


def main() -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--part", action="append", choices=["steps", "solves", "bare", "ops", "scaling"])
    p.add_argument("--scaling-rounds", type=int, default=3)
    p.add_argument("--lanes", type=int, default=128)
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--quick", action="store_true")
    p.add_argument("--json", default=None)
    args = p.parse_args()
    if args.quick:
        args.lanes, args.rounds = 16, 2
    parts = args.part or ["steps", "solves", "bare", "ops", "scaling"]

    import jax
    import profile_step

    info = C.machine_info(lanes=args.lanes, rounds=args.rounds, parts=parts)
    C.print_info(info)
    payload: dict = {"info": info}
    with jax.enable_x64(True):
        context = profile_step.setup(120.0)
        if "steps" in parts:
            rows = part_steps(context)
            payload["steps"] = rows
            print("## steps of one solve (diffrax's statistics)")
            print(
                C.table(
                    ["v0", "T01", "solve", "accepted", "rejected", "tried", "rejected share"],
                    [
                        [
                            r["v0"],
                            r["T01"],
                            r["solve"],
                            r["num_accepted_steps"],
                            r["num_rejected_steps"],
                            r["num_steps"],
                            r["num_rejected_steps"] / r["num_steps"],
                        ]
                        for r in rows
                    ],
                )
            )
        if "solves" in parts:
            rows = part_solves(context, args.lanes, args.rounds)
            payload["solves"] = rows
            print(f"\n## one solve of {args.lanes} identical lanes, one device")
            print(
                C.table(
                    [
                        "variant",
                        "median [s]",
                        "steps tried",
                        "ns / lane-step tried",
                        "ns / accepted",
                    ],
                    [
                        [
                            r["variant"],
                            r["median_s"],
                            r["steps_tried"],
                            r["ns_per_lane_step_tried"],
                            r["ns_per_lane_step_accepted"],
                        ]
                        for r in rows
                    ],
                )
            )
        if "bare" in parts:
            rows = part_bare(context, args.lanes, args.rounds)
            payload["bare"] = rows
            print(f"\n## the straight-line Tsit5 step alone, fixed step, {args.lanes} lanes")
            print(
                C.table(
                    ["copies", "projection", "ns / lane-step"],
                    [[r["copies"], r["projection"], r["ns_per_lane_step"]] for r in rows],
                )
            )
    if "ops" in parts:
        rows = part_ops(args.lanes, args.rounds)
        payload["ops"] = rows
        print(f"\n## one operation in a loop, {args.lanes} float64 values")
        print(C.table(["op", "ns / element"], [[r["op"], r["ns_per_element"]] for r in rows]))
    if "scaling" in parts:
        res = part_scaling(1 if args.quick else args.scaling_rounds)
        payload["scaling"] = res
        med = res["median_wall_s"]
        print("\n## the section, one core against one core, both against both (medians)")
        print(C.table(["run", "median wall [s]"], [[k, v] for k, v in med.items()]))
        print(
            f"library all devices / 1 core speed-up {res['library_speedup_all_devices']:.2f}, "
            f"C OpenMP speed-up {res['c_speedup_openmp']:.2f}; library / C on one core "
            f"{res['library_1_core_over_c_1_core']:.2f}, on both "
            f"{res['library_all_devices_over_c_openmp']:.2f}"
        )
    info["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    print(f"\nload average at the end: {info['load_average_end']}")
    C.save_json(args.json, payload)


if __name__ == "__main__":
    main()
