"""Where the time of a vmapped solve goes: a step-count-matched profile (issue 3).

``classify_grid`` runs every chunk as one ``jax.vmap``-ped diffrax while loop: each loop
iteration makes one Runge-Kutta step (accepted or rejected) for *all* lanes, so

    time of a chunk = sum over the two solves of  iterations x cost(iteration, lanes).

This script measures ``cost(iteration, lanes)`` directly, with no lane imbalance: N
identical lanes (the paper's regular point v0 = 2.5, T01 = 30, T02 = 19.62, shortened
horizon), whose iteration count is known exactly (the diffrax step statistics of the
same solves, run once unbatched). It reports the cost per iteration and per
lane-iteration for several N, fits ``cost = a + b N`` (``a``: fixed per-iteration
overhead of the loop, ``b``: per-lane work), and compares with the C reference's cost
per attempted step on the same point. It also counts the XLA operations executed per
iteration of the compiled loops (each fusion / copy / nested loop is one kernel call on
the CPU).

Usage::

    python benchmarks/profile_step.py                   # lanes 1,16,128,512,2040, t_end 20
    python benchmarks/profile_step.py --quick
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
from collections import Counter

import _common as C
import numpy as np

POINT = {"v0": 2.5, "T01": 30.0, "T02": 19.62}


def setup(t_end: float, dtype="float64"):
    """``(dtype, context)``: the sweep context ``(template, protocol, numerics)`` of
    ``classify_grid`` at this horizon (the paper's system, default numerics)."""
    import jax

    dt = np.dtype(dtype)
    with jax.enable_x64(dt == np.float64):
        context = C.sweep_context(dtype=dt, t_end=t_end, t_transient=t_end / 2)
    return dt, context


def points(n: int, point: dict | None = None) -> dict[str, np.ndarray]:
    import stickslip_jax as ss

    point = POINT if point is None else point
    return {k: np.full(n, point.get(k, v)) for k, v in ss.DEFAULT_PARAMETERS.items()}


def solve_statistics(dt, context, point: dict | None = None) -> list[dict[str, int]]:
    """diffrax step statistics of the two solves of ``point`` (default POINT;
    unbatched, eager)."""
    import jax

    from stickslip_jax.indicators import classify_point
    from stickslip_jax.models import with_parameters
    from stickslip_jax.sweep import chunk_values

    def run():
        with jax.enable_x64(dt == np.float64):
            values = {k: v[0] for k, v in chunk_values(points(1, point), 0, 1, 1, dt).items()}
            template, protocol, numerics = context
            classify_point(with_parameters(template, values), protocol, numerics)

    return C.diffrax_statistics(run)


def time_lanes(n: int, dt, context, reps: int):
    import jax

    from stickslip_jax.sweep import CLASSIFY, Sweep, run_chunks

    with jax.enable_x64(dt == np.float64):
        pts = points(n)
        run = lambda: run_chunks(Sweep(CLASSIFY, context, n, dt), pts)
        _, first, _ = C.timed(run)
        out, t = C.repeat(run, reps)
    return first, t, out


# --------------------------------------------------------------------------------------
# HLO: operations executed per iteration of the compiled solver loops
# --------------------------------------------------------------------------------------

FREE_OPS = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast"}


def _op_name(line: str) -> str:
    i = line.find(" = ")
    if i < 0:
        return "?"
    rest = line[i + 3 :]
    if rest.startswith("("):  # tuple type: skip to the matching parenthesis
        depth = 0
        j = 0
        for j, ch in enumerate(rest):  # noqa: B007 (j is used after the loop)
            depth += ch == "("
            depth -= ch == ")"
            if depth == 0:
                break
        rest = rest[j + 1 :].lstrip()
    else:
        rest = rest.split(" ", 1)[1] if " " in rest else rest
    return rest.split("(", 1)[0]


def hlo_loop_summary(hlo: str) -> list[dict]:
    """For each top-level while loop of the entry computation: kernels per iteration."""
    comps: dict[str, list[str]] = {}
    cur = None
    entry = None
    for line in hlo.splitlines():
        m = re.match(r"^(ENTRY )?%?([\w.\-]+) .*\{$", line)
        if m and not line.startswith(" "):
            cur = m.group(2)
            comps[cur] = []
            if m.group(1):
                entry = cur
            continue
        if line.startswith("}"):
            cur = None
        elif cur and line.strip():
            comps[cur].append(line.strip())

    def kernels(name: str, seen=()) -> tuple[Counter, list]:
        """Executed ops of a computation; nested loops/calls listed separately."""
        ops = Counter()
        nested = []
        for line in comps.get(name, []):
            op = _op_name(line)
            if op in FREE_OPS:
                continue
            ops[op] += 1
            if op == "while":
                body = re.search(r"body=%?([\w.\-]+)", line).group(1)
                nested.append(("while", body, kernels(body, (*seen, name))))
            elif op == "call":
                callee = re.search(r"to_apply=%?([\w.\-]+)", line).group(1)
                nested.append(("call", callee, kernels(callee, (*seen, name))))
        return ops, nested

    out = []
    for line in comps.get(entry, []):
        if _op_name(line) == "while":
            body = re.search(r"body=%?([\w.\-]+)", line).group(1)
            ops, nested = kernels(body)
            out.append(
                {
                    "body_kernels": sum(ops.values()),
                    "by_op": dict(ops.most_common()),
                    "nested": [
                        {
                            "kind": kind,
                            "kernels": sum(o.values()),
                            "nested_loops": sum(1 for k in sub if k[0] == "while"),
                        }
                        for kind, _, (o, sub) in nested
                    ],
                }
            )
    return out


def hlo_text(n: int, dt, context) -> str:
    """The compiled HLO of the one-pass batch (``_common.classify_batch``: nominal and
    twin solve in one function, so both solver loops are in its entry computation)."""
    import jax

    from stickslip_jax.sweep import chunk_values

    with jax.enable_x64(dt == np.float64):
        values = chunk_values(points(n), 0, n, n, dt)
        return C.classify_batch().lower(values, *context).compile().compiled.as_text()


def _category(name: str) -> str:
    """Coarse class of an XLA CPU thunk by its HLO name."""
    n = name.lower()
    if n.startswith("runtime"):
        return "runtime between thunks (dispatch, host)"
    if n.startswith("while"):
        return "while-loop control (self time)"
    if n.startswith("copy"):
        return "copy (copy*, copy_bitcast_fusion)"
    if "dynamic-update-slice" in n or "dynamic_update_slice" in n:
        return "stage/buffer update (dynamic-update-slice fusions)"
    if n.startswith("select"):
        return "select-rooted loop fusions (monitor updates, masking)"
    if "ynn" in n:
        return "YNNPACK library fusions (here: the controller's error-norm reduction)"
    if n.startswith("dot"):
        return "dot (RK stage linear combinations)"
    if "concatenate" in n or "transpose" in n:
        return "concatenate / transpose fusions"
    return "other fusions (vector field, controller, monitors)"


def trace_profile(n: int, dt, context, trace_dir) -> dict:
    """Per-kernel self time of one steady run of ``n`` identical lanes (JAX profiler).

    XLA's CPU runtime records one event per executed thunk (fusion, copy, while, ...);
    nested thunks (the bodies of while loops) are events inside their loop's event, so
    the self time of an event is its duration minus that of its direct children.
    Kernels executed inside a nested while loop (the Runge-Kutta stage loop inside the
    step loop) are reported separately from those of the step loop body. The levels
    rely on the nesting recorded on one thread: when a loop's own event is recorded on
    another thread, its body's kernels show one level too high (e.g. step-loop kernels
    as "outside the loops"); the per-kernel and per-category figures do not depend on it.
    """
    import glob
    from collections import defaultdict

    import jax

    from stickslip_jax.sweep import CLASSIFY, Sweep, run_chunks

    with jax.enable_x64(dt == np.float64):
        pts = points(n)
        run = lambda: run_chunks(Sweep(CLASSIFY, context, n, dt), pts)
        run()
        _, w_plain, _ = C.timed(run)
        with jax.profiler.trace(str(trace_dir)):
            _, w_traced, _ = C.timed(run)
    files = sorted(glob.glob(f"{trace_dir}/**/*.xplane.pb", recursive=True), key=os.path.getmtime)
    pd = jax.profiler.ProfileData.from_file(files[-1])
    self_ns: dict[str, float] = defaultdict(float)
    calls: Counter = Counter()
    depth_ns: dict[str, float] = defaultdict(float)
    total_kernel_ns = 0.0
    for plane in pd.planes:
        if "CPU" not in plane.name:
            continue
        for line in plane.lines:
            if not line.name.startswith("tf_XLAEigen"):
                continue
            evs = sorted(
                ((e.start_ns, e.start_ns + e.duration_ns, e.name) for e in line.events),
                key=lambda x: (x[0], -x[1]),
            )
            stack: list[list] = []  # [end, name, child_ns, n_while_ancestors, duration]
            out = []
            for start, end, name in evs:
                while stack and stack[-1][0] <= start:
                    out.append((stack.pop(), None))
                whiles = sum(1 for it in stack if it[1].startswith("while"))
                if stack:
                    stack[-1][2] += end - start
                stack.append([end, name, 0.0, whiles, end - start])
            while stack:
                out.append((stack.pop(), None))
            for (_end, name, child, whiles, dur), _ in out:
                if name.startswith(("ThunkExecutor", "ThreadExecutor")):
                    continue  # containers (loop bodies, the program): their gaps are dispatch
                own = max(dur - child, 0.0)
                name = name.removeprefix("end: ")
                base = name.split(".")[0]
                self_ns[base] += own
                calls[base] += 1
                cat = _category(name)
                level = (
                    "stage loop (while inside the step loop)"
                    if whiles >= 2
                    else "step loop body"
                    if whiles == 1
                    else "outside the loops"
                )
                depth_ns[f"{cat} | {level}"] += own
                total_kernel_ns += own
    by_cat: dict[str, float] = defaultdict(float)
    gap = w_traced - total_kernel_ns / 1e9
    depth_ns["runtime between thunks (dispatch, host) | -"] = max(gap, 0.0) * 1e9
    total_kernel_ns += max(gap, 0.0) * 1e9
    for key, v in depth_ns.items():
        by_cat[key.split(" | ")[0]] += v
    return {
        "lanes": n,
        "run_wall_s": w_plain,
        "traced_run_wall_s": w_traced,
        "recorded_self_time_s": total_kernel_ns / 1e9,
        "note": "shares are of the traced run's wall time; 'runtime between thunks' is that "
        "wall time minus the self time of all recorded thunks",
        "by_category_s": {k: v / 1e9 for k, v in sorted(by_cat.items(), key=lambda x: -x[1])},
        "by_category_and_level_s": {
            k: v / 1e9 for k, v in sorted(depth_ns.items(), key=lambda x: -x[1])
        },
        "top_kernels": [
            {"name": k, "self_s": v / 1e9, "calls": calls[k]}
            for k, v in sorted(self_ns.items(), key=lambda x: -x[1])[:25]
        ],
    }


def c_cost_per_attempt(t_end: float, reps: int = 200) -> dict[str, float]:
    """The C reference on POINT, repeated: seconds per attempted step."""
    import c_compare

    exe = c_compare.build()
    pts = C.BUILD / "profile_point.txt"
    pts.write_text("\n".join(f"{POINT['v0']} {POINT['T01']} {POINT['T02']}" for _ in range(reps)))
    res = C.BUILD / "profile_point_out.txt"
    proc = subprocess.run(
        [
            str(exe),
            str(res),
            "--points",
            str(pts),
            "--t-end",
            str(t_end),
            "--t-transient",
            str(t_end / 2),
            "--reps",
            "3",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    fields = proc.stdout.split()
    wall, cpu = float(fields[1]), float(fields[5])
    row = np.loadtxt(res)[0]
    attempts = row[-2] + row[-1]
    return {
        "attempts_per_point": float(attempts),
        "wall_per_attempt_s": wall / reps / attempts,
        "cpu_per_attempt_s": cpu / reps / attempts,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--lanes", type=lambda s: [int(x) for x in s.split(",")], default=None)
    ap.add_argument("--t-end", type=float, default=None)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--dtype", default="float64", choices=["float64", "float32"])
    ap.add_argument(
        "--trace",
        type=int,
        default=None,
        help="also profile one run of this many lanes with jax.profiler (per-kernel self time)",
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    lanes = args.lanes or ([1, 16] if args.quick else [1, 16, 128, 512, 2040])
    t_end = args.t_end or (5.0 if args.quick else 20.0)

    info = C.machine_info(
        benchmark="profile_step", dtype=args.dtype, point=POINT, t_end=t_end, t_transient=t_end / 2
    )
    C.print_info(info)
    dt, context = setup(t_end, args.dtype)
    stats = solve_statistics(dt, context)
    iters = sum(s["num_steps"] for s in stats)
    print("diffrax statistics of the two solves (nominal, nominal+twin):", stats)
    print(f"loop iterations per chunk (identical lanes): {iters}\n")

    rows, recs = [], []
    for n in lanes:
        first, t, out = time_lanes(n, dt, context, args.reps)
        per_iter = t.median / iters
        recs.append(
            {
                "lanes": n,
                "first_call_s": first,
                "steady": t.as_dict(),
                "per_iteration_s": per_iter,
                "per_lane_iteration_s": per_iter / n,
                "cpu_per_lane_iteration_s": t.median_cpu / iters / n,
                "n_steps": int(out["n_steps"][0]),
            }
        )
        rows.append(
            [
                n,
                first,
                t.median,
                t.median_cpu,
                1e6 * per_iter,
                1e9 * per_iter / n,
                1e9 * t.median_cpu / iters / n,
            ]
        )
        print(f"  lanes {n}: {t.median:.3f} s", flush=True)
    lanes_arr = np.array([r["lanes"] for r in recs], float)
    # Fit on the CPU time (the machine is shared: wall time includes waiting for a core),
    # over 16 <= N <= 512 lanes: beyond, the per-lane cost grows (cache), see the table.
    cost = np.array([r["cpu_per_lane_iteration_s"] * r["lanes"] for r in recs])
    sel = (lanes_arr >= 16) & (lanes_arr <= 512)
    if sel.sum() < 2:
        sel = np.ones_like(lanes_arr, bool)
    b, a = np.polyfit(lanes_arr[sel], cost[sel], 1) if sel.sum() > 1 else (np.nan, cost[0])
    try:
        cref = c_cost_per_attempt(t_end)
    except (OSError, subprocess.CalledProcessError) as e:
        print(f"C reference not available: {e}")
        cref = None
    print(f"## cost of one loop iteration (one RK step of every lane), {args.dtype}")
    print(
        C.table(
            [
                "lanes N",
                "first call [s]",
                f"median of {args.reps} [s]",
                "CPU [s]",
                "per iteration [us]",
                "per lane-iteration [ns]",
                "CPU per lane-it. [ns]",
            ],
            rows,
        )
    )
    summary = [
        ["fit CPU per iteration = a + b N (16 <= N <= 512): a (fixed overhead) [us]", 1e6 * a],
        ["b (per lane) [ns]", 1e9 * b],
    ]
    if cref:
        summary += [
            [
                "C reference, per attempted step [ns] (wall / CPU)",
                f"{1e9 * cref['wall_per_attempt_s']:.0f} / {1e9 * cref['cpu_per_attempt_s']:.0f}",
            ],
            ["C attempts per point (this horizon)", cref["attempts_per_point"]],
            [
                "JAX per lane-iteration at the largest N / C per step (wall)",
                recs[-1]["per_lane_iteration_s"] / cref["wall_per_attempt_s"],
            ],
            [
                "JAX per lane-iteration at the largest N / C per step (CPU)",
                recs[-1]["cpu_per_lane_iteration_s"] / cref["cpu_per_attempt_s"],
            ],
        ]
    try:
        loops = hlo_loop_summary(hlo_text(lanes[0], dt, context))
        for k, lp in enumerate(loops):
            nested = ", ".join(f"{d['kind']} of {d['kernels']} kernels" for d in lp["nested"])
            summary.append(
                [
                    f"XLA kernels per iteration of solver loop {k + 1}",
                    f"{lp['body_kernels']} in the body (+ nested: {nested})",
                ]
            )
            summary.append([f"  by op, loop {k + 1}", lp["by_op"]])
    except Exception as e:  # the HLO text format is not a stable API
        print(f"HLO summary failed: {e!r}")
        loops = None
    print()
    print(C.table(["quantity", "value"], summary))
    prof = None
    if args.trace:
        prof = trace_profile(args.trace, dt, context, C.BUILD / "profile_trace")
        total = prof["recorded_self_time_s"]
        print()
        print(
            f"## jax.profiler: self time of the XLA CPU thunks, {args.trace} lanes "
            f"(run {prof['run_wall_s']:.3f} s untraced, {prof['traced_run_wall_s']:.3f} s "
            f"traced, {total:.3f} s recorded)"
        )
        print(
            C.table(
                ["category", "self time [s]", "share"],
                [[k, v, f"{100 * v / total:.1f}%"] for k, v in prof["by_category_s"].items()],
            )
        )
        print()
        print(
            C.table(
                ["category | level", "self time [s]", "share"],
                [
                    [k, v, f"{100 * v / total:.1f}%"]
                    for k, v in prof["by_category_and_level_s"].items()
                    if v / total > 0.005
                ],
            )
        )
        print()
        print(
            C.table(
                ["kernel (HLO name, suffix dropped)", "calls", "self time [s]", "share"],
                [
                    [k["name"], k["calls"], k["self_s"], f"{100 * k['self_s'] / total:.1f}%"]
                    for k in prof["top_kernels"]
                ],
            )
        )
    C.save_json(
        args.json,
        {
            "info": info,
            "solve_stats": stats,
            "iterations": iters,
            "lanes": recs,
            "fit_cpu_a_s": a,
            "fit_cpu_b_s": b,
            "c_reference": cref,
            "hlo_loops": loops,
            "trace_profile": prof,
        },
    )


if __name__ == "__main__":
    main()
