"""Benchmark 1 of issue 3: ``classify_grid`` on the paper's section.

The section T02 = 19.62, v0 = 0.1..4.0 (step 0.1) x T01 = 0..50 (step 1): 2040 points,
full protocol (t = 0..120, analysis window 60..120, twin trajectories, stick
statistics); ``classify_grid()`` with no grid arguments is exactly this.

Measured, on this machine, in one run:

1. **main**: ``classify_grid()`` with its defaults (float64, rtol = atol = 1e-8, band
   1e-5, chunk size from ``memory_budget``: the whole section in one chunk). The first
   call is compile + run; then the median of ``--reps`` steady runs (``classify_grid``
   returns a NumPy-backed Dataset, so every call is synchronous); compile time = first
   call - median steady run, and also the sum of JAX's own trace / lower / XLA-compile
   durations (``jax.monitoring``). The number of traces of ``classify_point`` and of
   XLA compilations during the steady runs must be 0 (no recompilation).
2. **solver statistics**: steps per point (``n_steps``, accepted steps of the two
   solves), and lane utilisation of the vmapped batch, ``mean(n_steps) / max(n_steps)``
   per chunk (a vmapped adaptive solve steps every lane until the slowest finishes).
3. **chunk sizes** (``--chunk-sizes``): time, compile time and utilisation per chunk size.
4. **ordering** (``--orderings``): the same chunks with the points in grid order
   (neighbours together), shuffled, and sorted by their step count (an oracle: the best
   any ordering can do), through the engine of ``classify_grid``
   (``stickslip_jax.sweep.run_chunks``).
5. **peak memory** (``--rss``): peak RSS of fresh subprocesses at t_end = 120 vs 240 with
   the same chunk size, and for several chunk sizes.

``--quick`` shrinks everything (8 x 8 grid, t_end = 30) so the script runs in well under
a minute as a smoke test; its numbers are not benchmarks.

Usage::

    python benchmarks/section.py                      # main + chunk sizes + ordering + RSS
    python benchmarks/section.py --quick              # smoke run
    python benchmarks/section.py --only main --reps 5
    python benchmarks/section.py --json benchmarks/build/section.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import _common as C
import numpy as np

QUICK_V0 = 8
QUICK_T01 = 8


# --------------------------------------------------------------------------------------
# JAX instrumentation: compile events and trace counts
# --------------------------------------------------------------------------------------


class CompileLog:
    """Counts JAX compile events (trace, lowering, XLA backend compile) and their time."""

    def __init__(self):
        import jax

        self.events: list[tuple[str, float]] = []
        jax.monitoring.register_event_duration_secs_listener(self._listen)

    def _listen(self, name, duration, **kwargs):
        if name.startswith("/jax/core/compile/"):
            self.events.append((name.rsplit("/", 1)[-1], float(duration)))

    def mark(self) -> int:
        return len(self.events)

    def since(self, mark: int) -> dict[str, float]:
        ev = self.events[mark:]
        return {
            "backend_compiles": sum(1 for n, _ in ev if n == "backend_compile_duration"),
            "compile_s": sum(d for _, d in ev),
        }


class TraceCounter:
    """Counts traces of ``nominal_pass`` and ``twin_pass`` (the functions vmapped inside
    the two jitted batches of ``classify_grid``).

    ``sweep.nominal_batch`` and ``sweep.twin_batch`` look them up in their module
    (``stickslip_jax.sweep._batch``) at trace time, so wrapping the module attributes
    counts every (re)trace without touching the library.
    """

    def __init__(self):
        from stickslip_jax.sweep import _batch

        self.count = 0
        for name in ("nominal_pass", "twin_pass"):
            original = getattr(_batch, name)

            def counted(*args, _original=original, **kwargs):
                self.count += 1
                return _original(*args, **kwargs)

            setattr(_batch, name, counted)


# --------------------------------------------------------------------------------------
# Grid, engine and statistics
# --------------------------------------------------------------------------------------


def section_axes(quick: bool):
    import stickslip_jax as ss

    v0, t01 = ss.paper_axis("v0"), ss.paper_axis("T01")
    if quick:
        # Every 5th v0 and 6th T01: a spread-out 8 x 8 sample of the section.
        v0, t01 = v0[::5][:QUICK_V0], t01[::6][:QUICK_T01]
    return v0, t01


def protocol_kwargs(quick: bool, t_end: float | None = None) -> dict[str, float]:
    if t_end is None:
        t_end = 30.0 if quick else 120.0
    return {"t_end": t_end, "t_transient": 15.0 if quick else 60.0}


def run_classify(quick: bool, chunk_size=None, dtype="float64", t_end=None):
    """One ``classify_grid`` call on the section (or its quick sample)."""
    import stickslip_jax as ss

    if quick:
        v0, t01 = section_axes(True)
        return ss.classify_grid(
            v0=v0,
            T01=t01,
            T02=ss.PAPER_SECTION_T02,
            chunk_size=chunk_size,
            dtype=dtype,
            **protocol_kwargs(True, t_end),
        )
    if t_end is None:
        return ss.classify_grid(chunk_size=chunk_size, dtype=dtype)
    return ss.classify_grid(chunk_size=chunk_size, dtype=dtype, **protocol_kwargs(False, t_end))


class Engine:
    """``sweep.run_chunks`` on the section's points in a chosen order.

    ``grid``: the section's ``sweep.Grid`` (``points``: every parameter of the paper's
    ``TwoMassBelt``, flat); ``context``: ``(template, protocol, numerics)`` exactly as
    ``classify_grid`` builds them (``_common.sweep_context``).
    """

    def __init__(self, quick: bool, dtype="float64"):
        import jax

        import stickslip_jax as ss
        from stickslip_jax import models
        from stickslip_jax.sweep import make_grid

        self.jax = jax
        self.dt = np.dtype(dtype)
        v0, t01 = section_axes(quick)
        self.system = models.TwoMassBelt()
        self.grid = make_grid(self.system, {"v0": v0, "T01": t01, "T02": ss.PAPER_SECTION_T02})
        with jax.enable_x64(self.dt == np.float64):
            self.context = C.sweep_context(self.system, dtype=self.dt, **protocol_kwargs(quick))
        self.template, self.protocol, self.numerics = self.context

    @property
    def size(self) -> int:
        return self.grid.size

    def sweep(self, chunk_size: int, fn=None, devices=None):
        """A ``sweep.Sweep`` of ``fn`` (default ``sweep.CLASSIFY``, the library's two
        passes) over this context."""
        from stickslip_jax.sweep import CLASSIFY, Sweep

        return Sweep(CLASSIFY if fn is None else fn, self.context, chunk_size, self.dt, devices)

    def run(self, order: np.ndarray, chunk_size: int) -> dict[str, np.ndarray]:
        """Outputs in grid order, computed with the points permuted by ``order``."""
        from stickslip_jax.sweep import run_chunks

        points = {k: v[order] for k, v in self.grid.points.items()}
        with self.jax.enable_x64(self.dt == np.float64):
            out = run_chunks(self.sweep(chunk_size), points)
        inverse = np.empty_like(order)
        inverse[order] = np.arange(len(order))
        return {k: v[inverse] for k, v in out.items()}


def lane_utilisation(n_steps_in_run_order: np.ndarray, chunk_size: int) -> dict[str, float]:
    """Utilisation of the vmapped lanes, chunk by chunk (the last chunk is padded by
    repeating its final point, as ``sweep.chunk_values`` does).

    ``mean_chunk``: the mean over chunks of ``mean(n) / max(n)``; ``aggregate``: useful
    lane-steps / lane-steps executed = ``sum(n) / sum_chunks(chunk_size * max(n))``.
    """
    n = np.asarray(n_steps_in_run_order, dtype=np.float64)
    ratios, executed = [], 0.0
    for start in range(0, len(n), chunk_size):
        block = n[start : start + chunk_size]
        padded = np.concatenate([block, np.repeat(block[-1:], chunk_size - len(block))])
        ratios.append(padded.mean() / padded.max())
        executed += chunk_size * padded.max()
    return {
        "mean_chunk": float(np.mean(ratios)),
        "aggregate": float(n.sum() / executed),
        "chunks": len(ratios),
    }


def two_pass_utilisation(ds, dtype, quick: bool) -> dict:
    """Lane utilisation of the two passes as ``classify_grid`` runs them.

    The nominal pass's step counts are recomputed (``sweep.nominal_batch`` on the
    section in grid order, chunk by chunk; bit for bit those of the sweep), the twin
    pass's are ``n_steps`` minus them; pass 1 runs in grid order, pass 2 sorted by the
    nominal step counts (per group of ``SORT_GROUP_CHUNKS`` chunks per device).
    """
    import jax

    from stickslip_jax.sweep import SORT_GROUP_CHUNKS, nominal_batch, run_chunks

    eng = Engine(quick, dtype)
    chunk = int(ds.attrs["chunk_size"])
    n_total = ds.n_steps.transpose("v0", "T01").values.ravel().astype(np.int64)
    with jax.enable_x64(eng.dt == np.float64):
        first = run_chunks(eng.sweep(chunk, nominal_batch), eng.grid.points)
    n_nom = np.asarray(first["n_steps"], np.int64)
    n_twin = n_total - n_nom
    group = chunk * SORT_GROUP_CHUNKS * jax.local_device_count()
    order = np.concatenate(
        [
            start + np.argsort(n_nom[start : start + group], kind="stable")
            for start in range(0, len(n_nom), group)
        ]
    )
    sorted_twin = lane_utilisation(n_twin[order], chunk)
    return {
        "nominal_pass_grid_order": lane_utilisation(n_nom, chunk),
        "twin_pass_grid_order": lane_utilisation(n_twin, chunk),
        "twin_pass_sorted_by_nominal": sorted_twin,
        "twin_pass_oracle_sorted": lane_utilisation(np.sort(n_twin), chunk),
        "nominal_pass_oracle_sorted": lane_utilisation(np.sort(n_nom), chunk),
        "mean_steps_nominal_twin": [float(n_nom.mean()), float(n_twin.mean())],
        "corr_nominal_twin": float(np.corrcoef(n_nom, n_twin)[0, 1]),
    }


def step_stats(n_steps: np.ndarray) -> dict[str, float]:
    n = np.asarray(n_steps, dtype=np.float64).ravel()
    return {
        "mean": float(n.mean()),
        "median": float(np.median(n)),
        "min": float(n.min()),
        "max": float(n.max()),
        "total": float(n.sum()),
    }


# --------------------------------------------------------------------------------------
# Parts of the benchmark
# --------------------------------------------------------------------------------------


def part_main(args, log: CompileLog, traces: TraceCounter) -> dict:
    print("## 1-2. classify_grid() on the section: compile, steady runs, solver statistics")
    mark, tr0 = log.mark(), traces.count
    ds, w_first, c_first = C.timed(lambda: run_classify(args.quick, dtype=args.dtype))
    first = log.since(mark)
    n_traces_first = traces.count - tr0
    mark, tr0 = log.mark(), traces.count
    ds, steady = C.repeat(lambda: run_classify(args.quick, dtype=args.dtype), args.reps)
    again = log.since(mark)
    n_traces_steady = traces.count - tr0
    chunk = int(ds.attrs["chunk_size"])
    n = ds.n_steps.values.ravel()
    util = lane_utilisation(n, chunk)
    util2 = two_pass_utilisation(ds, args.dtype, args.quick)
    stats = step_stats(n)
    status = np.bincount(ds.status.values.ravel().astype(int), minlength=5).tolist()
    res = {
        "points": int(n.size),
        "chunk_size": chunk,
        "first_call_wall_s": w_first,
        "first_call_cpu_s": c_first,
        "steady": steady.as_dict(),
        "compile_s_first_minus_median": w_first - steady.median,
        "compile_cpu_s_first_minus_median": c_first - steady.median_cpu,
        "jax_compile_events_first_call": first,
        "jax_compile_events_steady_runs": again,
        "pass_traces_first_call": n_traces_first,
        "pass_traces_steady_runs": n_traces_steady,
        "per_point_ms": 1e3 * steady.median / n.size,
        "n_steps": stats,
        "lane_utilisation": util,
        "lane_utilisation_two_pass": util2,
        "status_counts": status,
        "chaotic_fraction": ds.chaotic.values.mean(axis=tuple(range(ds.chaotic.ndim - 1))).tolist(),
        "peak_rss_mib_so_far": C.peak_rss_mib(),
    }
    rows = [
        ["points", n.size],
        ["chunk size (default)", chunk],
        ["first call (compile + run) [s]", w_first],
        [f"steady run, median of {args.reps} [s] (wall)", steady.median],
        ["steady runs, all [s]", ", ".join(f"{x:.2f}" for x in steady.wall)],
        ["steady run, median CPU time, all threads [s]", steady.median_cpu],
        [
            "compile = first - median [s] (wall / CPU)",
            f"{w_first - steady.median:.1f} / {c_first - steady.median_cpu:.1f}",
        ],
        ["JAX trace+lower+XLA compile, first call [s]", first["compile_s"]],
        [
            "XLA compilations, first call / steady runs",
            f"{first['backend_compiles']} / {again['backend_compiles']}",
        ],
        [
            "nominal_pass + twin_pass traces, first call / steady runs",
            f"{n_traces_first} / {n_traces_steady}",
        ],
        ["per point [ms]", 1e3 * steady.median / n.size],
        [
            "n_steps per point: mean / median / min / max",
            f"{stats['mean']:.0f} / {stats['median']:.0f} / "
            f"{stats['min']:.0f} / {stats['max']:.0f}",
        ],
        [
            "lane utilisation of the total n_steps in grid order (a one-pass run)",
            f"{util['mean_chunk']:.3f} / {util['aggregate']:.3f}",
        ],
        [
            "utilisation, aggregate: nominal pass / twin pass sorted (grid order, oracle)",
            f"{util2['nominal_pass_grid_order']['aggregate']:.3f} / "
            f"{util2['twin_pass_sorted_by_nominal']['aggregate']:.3f} "
            f"({util2['twin_pass_grid_order']['aggregate']:.3f}, "
            f"{util2['twin_pass_oracle_sorted']['aggregate']:.3f})",
        ],
        [
            "mean steps nominal / twin solve, their correlation",
            f"{util2['mean_steps_nominal_twin'][0]:.0f} / "
            f"{util2['mean_steps_nominal_twin'][1]:.0f}, {util2['corr_nominal_twin']:.3f}",
        ],
        ["status counts (ok, max_steps, nonfinite, escaped, error)", status],
        ["peak RSS of this process so far [MiB]", C.peak_rss_mib()],
    ]
    print(C.table(["quantity", "value"], rows))
    print()
    if args.save_dataset:
        np.savez(
            args.save_dataset,
            v0=ds.v0.values,
            T01=ds.T01.values,
            n_steps=ds.n_steps.values,
            amplitude=ds.amplitude.values,
            divergence=ds.divergence.values,
            chaotic=ds.chaotic.values,
            max_stick_time=ds.max_stick_time.values,
            stick_count=ds.stick_count.values,
            stick_fraction=ds.stick_fraction.values,
            stick_class=ds.stick_class.values,
            brief_stick=ds.brief_stick.values,
            status=ds.status.values,
        )
        print(f"dataset arrays saved to {args.save_dataset}")
    return res


def part_chunks(args, log: CompileLog) -> list[dict]:
    print("## 3. chunk sizes (classify_grid(chunk_size=...))")
    out, rows = [], []
    for cs in args.chunk_sizes:
        mark = log.mark()
        _, w_first, _ = C.timed(
            lambda cs=cs: run_classify(args.quick, chunk_size=cs, dtype=args.dtype)
        )
        comp = log.since(mark)
        ds, t = C.repeat(
            lambda cs=cs: run_classify(args.quick, chunk_size=cs, dtype=args.dtype), args.chunk_reps
        )
        n = ds.n_steps.values.ravel()
        cs_eff = int(ds.attrs["chunk_size"])
        util = lane_utilisation(n, cs_eff)
        rec = {
            "chunk_size": cs_eff,
            "first_call_s": w_first,
            "jax_compile_s": comp["compile_s"],
            "steady": t.as_dict(),
            "lane_utilisation": util,
        }
        out.append(rec)
        rows.append(
            [
                cs_eff,
                util["chunks"],
                w_first,
                comp["compile_s"],
                t.median,
                t.median_cpu,
                util["mean_chunk"],
                util["aggregate"],
            ]
        )
    print(
        C.table(
            [
                "chunk size",
                "chunks",
                "first call [s]",
                "JAX compile [s]",
                f"steady median of {args.chunk_reps} [s]",
                "CPU [s]",
                "util. per chunk",
                "util. aggregate",
            ],
            rows,
        )
    )
    print()
    return out


def part_ordering(args) -> list[dict]:
    print("## 4. ordering of the points in the chunks (sweep.run_chunks, same compiled fn)")
    eng = Engine(args.quick, args.dtype)
    grid_order = np.arange(eng.size)
    rng = np.random.default_rng(0)
    shuffled = rng.permutation(eng.size)
    out, rows = [], []
    for cs in args.order_chunk_sizes:
        cs = min(cs, eng.size)
        eng.run(grid_order, cs)  # compile (or reuse) for this chunk size
        res_grid, t_grid = C.repeat(lambda cs=cs: eng.run(grid_order, cs), args.chunk_reps)
        n = res_grid["n_steps"]
        by_cost = np.argsort(n, kind="stable")
        orders = {"grid order (neighbours together)": (grid_order, t_grid)}
        for name, order in (("shuffled", shuffled), ("sorted by n_steps (oracle)", by_cost)):
            _, t = C.repeat(lambda o=order, cs=cs: eng.run(o, cs), args.chunk_reps)
            orders[name] = (order, t)
        for name, (order, t) in orders.items():
            util = lane_utilisation(n[order], cs)
            out.append(
                {
                    "chunk_size": cs,
                    "ordering": name,
                    "steady": t.as_dict(),
                    "lane_utilisation": util,
                }
            )
            rows.append([cs, name, t.median, t.median_cpu, util["mean_chunk"], util["aggregate"]])
    print(
        C.table(
            [
                "chunk size",
                "ordering",
                f"median of {args.chunk_reps} [s]",
                "CPU [s]",
                "util. per chunk",
                "util. aggregate",
            ],
            rows,
        )
    )
    print()
    return out


def rss_child(args) -> None:
    """Entry of the ``--rss`` subprocesses: one run, then print peak RSS as JSON."""
    import jax  # noqa: F401

    import stickslip_jax  # noqa: F401

    base = C.peak_rss_mib()
    t0 = time.perf_counter()
    ds = run_classify(args.quick, chunk_size=args.chunk_size, dtype=args.dtype, t_end=args.t_end)
    wall = time.perf_counter() - t0
    print(
        json.dumps(
            {
                "t_end": args.t_end,
                "chunk_size": int(ds.attrs["chunk_size"]),
                "points": int(ds.n_steps.size),
                "rss_after_import_mib": base,
                "peak_rss_mib": C.peak_rss_mib(),
                "wall_s": wall,
                "mean_n_steps": float(ds.n_steps.values.mean()),
            }
        )
    )


def part_rss(args) -> list[dict]:
    print("## 5. peak RSS (fresh process per row: import + compile + one run)")
    base_t = 30.0 if args.quick else 120.0
    cases = [(base_t, args.rss_chunk), (2 * base_t, args.rss_chunk)]
    cases += [(base_t, cs) for cs in args.chunk_sizes if cs != args.rss_chunk]
    out, rows = [], []
    for t_end, cs in cases:
        cmd = [
            sys.executable,
            __file__,
            "--rss-child",
            "--t-end",
            str(t_end),
            "--chunk-size",
            str(cs),
            "--dtype",
            args.dtype,
        ]
        if args.quick:
            cmd.append("--quick")
        proc = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rec = json.loads(proc.stdout.strip().splitlines()[-1])
        out.append(rec)
        rows.append(
            [
                rec["t_end"],
                rec["chunk_size"],
                rec["points"],
                rec["mean_n_steps"],
                rec["rss_after_import_mib"],
                rec["peak_rss_mib"],
                rec["wall_s"],
            ]
        )
    print(
        C.table(
            [
                "t_end [s]",
                "chunk size",
                "points",
                "mean n_steps",
                "RSS after import [MiB]",
                "peak RSS [MiB]",
                "wall [s]",
            ],
            rows,
        )
    )
    print()
    return out


def main(argv=None) -> None:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="8 x 8 sample, t_end = 30 (smoke test)")
    p.add_argument("--reps", type=int, default=3, help="steady runs of the main measurement")
    p.add_argument("--chunk-reps", type=int, default=1, help="steady runs per chunk/ordering row")
    p.add_argument(
        "--chunk-sizes",
        type=lambda s: [int(x) for x in s.split(",")],
        default=None,
        help="default 64,256,1024,2040 (quick: 16,64)",
    )
    p.add_argument(
        "--order-chunk-sizes",
        type=lambda s: [int(x) for x in s.split(",")],
        default=None,
        help="default 64,256 (quick: 16)",
    )
    p.add_argument("--rss-chunk", type=int, default=None, help="chunk size of the horizon test")
    p.add_argument(
        "--only",
        default="main,chunks,ordering,rss",
        help="comma-separated parts: main, chunks, ordering, rss",
    )
    p.add_argument("--dtype", default="float64", choices=["float64", "float32"])
    p.add_argument("--json", default=None, help="write all results to this JSON file")
    p.add_argument("--save-dataset", default=None, help="save the main Dataset arrays (.npz)")
    # internal: the --rss subprocesses
    p.add_argument("--rss-child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--t-end", type=float, default=None, help=argparse.SUPPRESS)
    p.add_argument("--chunk-size", type=int, default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.chunk_sizes is None:
        args.chunk_sizes = [16, 64] if args.quick else [64, 256, 1024, 2040]
    if args.order_chunk_sizes is None:
        args.order_chunk_sizes = [16] if args.quick else [64, 256]
    if args.rss_chunk is None:
        args.rss_chunk = 16 if args.quick else 256
    if args.rss_child:
        rss_child(args)
        return

    from stickslip_jax.numerics import DEFAULT_ATOL, DEFAULT_BAND, DEFAULT_RTOL

    info = C.machine_info(
        benchmark="section",
        dtype=args.dtype,
        rtol=DEFAULT_RTOL[args.dtype],
        atol=DEFAULT_ATOL[args.dtype],
        band=DEFAULT_BAND[args.dtype],
        solver="Tsit5 + sticking projection, PIDController(pcoeff=0, icoeff=1)",
        protocol=protocol_kwargs(args.quick),
        grid="quick 8x8 sample of the section"
        if args.quick
        else "section T02=19.62, v0=0.1..4.0 x T01=0..50 (2040 points)",
    )
    C.print_info(info)
    log, traces = CompileLog(), TraceCounter()
    parts = set(args.only.split(","))
    results: dict[str, object] = {"info": info}
    if "main" in parts:
        results["main"] = part_main(args, log, traces)
    if "chunks" in parts:
        results["chunks"] = part_chunks(args, log)
    if "ordering" in parts:
        results["ordering"] = part_ordering(args)
    if "rss" in parts:
        results["rss"] = part_rss(args)
    results["info"]["load_average_at_end"] = [round(x, 2) for x in __import__("os").getloadavg()]
    C.save_json(args.json, results)


if __name__ == "__main__":
    main()
