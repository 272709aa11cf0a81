"""GPU check of issue 3: CPU/GPU agreement, then the section and the cube timed on the GPU.

One short script, meant to finish in under 5 minutes on a CUDA machine with JAX
(``pip install -U "jax[cuda12]"`` next to this package):

1. **agreement**: a small grid (6 x 6 points of the section, full protocol, float64) on
   the CPU and on the GPU: chaotic flags, stick classes and status must be equal and
   amplitudes close (regular points: relative difference below 1e-6). Then float32 vs
   float64 on the GPU, for information (float32 runs with its own defaults, rtol = atol
   = 1e-6, band = 1e-3).
2. **section** (2040 points) in float32 and float64: first call (compile + run), then a
   steady run.
3. **cube** v0 x T01 x T02 = 40 x 51 x 51 (104,040 points) in float32 and float64,
   time-boxed: a sub-cube (``--sub-t02`` values of T02) is timed first with the cube's
   chunk size (compile + one steady run); the full cube is run only when its projected
   time fits the remaining budget, otherwise the cube time is extrapolated from the
   sub-cube (per chunk, the chunks being equal in size) and reported as such.

Items are run in that order and each is skipped, with a message, when the time budget
(``--budget``, default 270 s) would be exceeded. Without a GPU the script compares the
CPU with itself and times the CPU; use ``--quick`` there (smaller grids, t_end = 30).

Results are printed as tables and written as JSON to ``--json`` (default
``$OUT/gpu_check.json`` when ``$OUT`` is set, else ``benchmarks/build/gpu_check.json``).

Usage::

    python benchmarks/gpu_check.py              # on the GPU machine
    python benchmarks/gpu_check.py --quick      # smoke test on a CPU
"""

from __future__ import annotations

import argparse
import math
import os
import time

import _common as C
import numpy as np


class Clock:
    def __init__(self, budget: float):
        self.t0 = time.perf_counter()
        self.budget = budget

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    @property
    def left(self) -> float:
        return self.budget - self.elapsed


def timed_run(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def grids(quick: bool):
    import stickslip_jax as ss

    v0, t01, t02 = ss.paper_axis("v0"), ss.paper_axis("T01"), ss.paper_axis("T02")
    protocol = {"t_end": 30.0, "t_transient": 15.0} if quick else {}
    if quick:
        small = {"v0": v0[5::12][:3], "T01": t01[7::18][:3], "T02": ss.PAPER_SECTION_T02}
        section = {"v0": v0[::5], "T01": t01[::6][:8], "T02": ss.PAPER_SECTION_T02}
        cube = {"v0": v0[::10], "T01": t01[::12][:4], "T02": t02[::12][:4]}
    else:
        small = {"v0": v0[4::7][:6], "T01": t01[3::9][:6], "T02": ss.PAPER_SECTION_T02}
        section = {"v0": v0, "T01": t01, "T02": ss.PAPER_SECTION_T02}
        cube = {"v0": v0, "T01": t01, "T02": t02}
    return small, section, cube, protocol


def run_on(device, grid, *, dtype, chunk_size, protocol, progress=False):
    import jax

    import stickslip_jax as ss

    with jax.default_device(device):
        return ss.classify_grid(
            **grid, **protocol, dtype=dtype, chunk_size=chunk_size, progress=progress
        )


def agreement(ds_a, ds_b) -> dict:
    """Flags equal, and amplitude differences at points regular and ok in both."""
    ok = (ds_a.status.values == 0) & (ds_b.status.values == 0)
    eq = {}
    for name in ("chaotic", "stick_class", "status"):
        a, b = ds_a[name].values, ds_b[name].values
        eq[name] = f"{int((a == b).sum())}/{a.size}"
    regular = ok & (ds_a.chaotic.values.max(axis=-1) == 0) & (ds_b.chaotic.values.max(axis=-1) == 0)
    amp_a, amp_b = ds_a.amplitude.values[regular], ds_b.amplitude.values[regular]
    rel = np.abs(amp_a / amp_b - 1) if amp_a.size else np.zeros(0)
    return {
        **{f"{k}_equal": v for k, v in eq.items()},
        "regular_points": int(regular.sum()),
        "points": int(ds_a.status.size),
        "max_rel_amplitude_diff_regular": float(rel.max()) if rel.size else math.nan,
        "n_steps_ratio_mean": float(np.mean(ds_a.n_steps.values / ds_b.n_steps.values)),
    }


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="small grids, t_end = 30 (CPU smoke)")
    ap.add_argument("--budget", type=float, default=270.0, help="seconds for the whole script")
    ap.add_argument(
        "--section-chunk",
        type=int,
        default=None,
        help="chunk size of the section (default: the whole section)",
    )
    ap.add_argument(
        "--cube-chunk",
        type=int,
        default=None,
        help="chunk size of the cube (default: 34680 = a third of the cube)",
    )
    ap.add_argument(
        "--sub-t02",
        type=int,
        default=None,
        help="T02 values in the timed sub-cube (default: one cube chunk's worth)",
    )
    ap.add_argument("--dtypes", default="float32,float64")
    ap.add_argument(
        "--cache-dir",
        default=str(C.BUILD / "jax_cache"),
        help="persistent JAX compilation cache ('' to disable)",
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    clock = Clock(args.budget)

    import jax

    if args.cache_dir:
        jax.config.update("jax_compilation_cache_dir", args.cache_dir)
    cpu = jax.devices("cpu")[0]
    try:
        gpus = jax.devices("gpu")
    except RuntimeError:
        gpus = []
    gpu = gpus[0] if gpus else cpu
    have_gpu = bool(gpus)
    dev_name = getattr(gpu, "device_kind", str(gpu))
    info = C.machine_info(
        benchmark="gpu_check",
        accelerator=dev_name if have_gpu else "none",
        quick=args.quick,
        budget_s=args.budget,
    )
    C.print_info(info)
    if not have_gpu:
        print("WARNING: no GPU visible to JAX; the 'GPU' columns below are the CPU again.\n")
    small, section, cube, protocol = grids(args.quick)
    n_section = math.prod(np.size(v) for v in section.values())
    n_cube = math.prod(np.size(v) for v in cube.values())
    section_chunk = args.section_chunk or n_section
    cube_chunk = args.cube_chunk or (n_cube if args.quick else 34680)
    n_small = math.prod(np.size(v) for v in small.values())
    out: dict[str, object] = {"info": info, "skipped": []}

    def skip(what, need):
        msg = f"skipped {what}: needs ~{need:.0f} s, {clock.left:.0f} s left in the budget"
        print(msg)
        out["skipped"].append(msg)

    # 1. agreement -----------------------------------------------------------------
    print(f"## 1. CPU vs {'GPU' if have_gpu else 'CPU'} agreement ({n_small} points, float64)")
    ds_cpu, t_cpu = timed_run(
        lambda: run_on(cpu, small, dtype="float64", chunk_size=n_small, protocol=protocol)
    )
    ds_gpu, t_gpu = timed_run(
        lambda: run_on(gpu, small, dtype="float64", chunk_size=n_small, protocol=protocol)
    )
    agree = agreement(ds_gpu, ds_cpu)
    rows = [[k, v] for k, v in agree.items()]
    rows += [["CPU first call (compile + run) [s]", t_cpu], ["GPU first call [s]", t_gpu]]
    if "float32" in args.dtypes:
        ds32, _t32 = timed_run(
            lambda: run_on(gpu, small, dtype="float32", chunk_size=n_small, protocol=protocol)
        )
        a32 = agreement(ds32, ds_gpu)
        out["float32_vs_float64"] = a32
        rows += [[f"float32 vs float64 on the device: {k}", v] for k, v in a32.items()]
    ok = agree["chaotic_equal"].split("/")[0] == agree["chaotic_equal"].split("/")[1]
    ok &= agree["stick_class_equal"].split("/")[0] == agree["stick_class_equal"].split("/")[1]
    ok &= not (agree["max_rel_amplitude_diff_regular"] > 1e-6)
    rows.append(["AGREEMENT", "PASS" if ok else "FAIL"])
    out["agreement"] = {**agree, "pass": bool(ok)}
    print(C.table(["quantity", "value"], rows))
    print()

    # 2-3. section and cube -----------------------------------------------------------
    timings = []
    compile_estimate = max(t_gpu, 1.0)
    for dtype in args.dtypes.split(","):
        # section
        if clock.left < 2 * compile_estimate:
            skip(f"section {dtype}", 2 * compile_estimate)
            continue
        _, first = timed_run(
            lambda dtype=dtype: run_on(
                gpu, section, dtype=dtype, chunk_size=section_chunk, protocol=protocol
            )
        )
        ds, steady = timed_run(
            lambda dtype=dtype: run_on(
                gpu, section, dtype=dtype, chunk_size=section_chunk, protocol=protocol
            )
        )
        compile_estimate = max(compile_estimate, first - steady)
        timings.append(
            {
                "what": "section",
                "dtype": dtype,
                "points": n_section,
                "chunk_size": section_chunk,
                "first_call_s": first,
                "steady_s": steady,
                "extrapolated": False,
                "mean_n_steps": float(ds.n_steps.mean()),
            }
        )
        # cube: sub-cube first (compile + one steady run), then full cube if it fits
        t02 = np.atleast_1d(cube["T02"])
        per_t02 = n_cube // t02.size
        n_sub_t02 = args.sub_t02 or max(1, min(t02.size, math.ceil(cube_chunk / per_t02)))
        sub = {**cube, "T02": t02[:n_sub_t02]}
        n_sub = per_t02 * n_sub_t02
        need = compile_estimate + 2 * (steady * n_sub / n_section)
        if clock.left < need:
            skip(f"cube {dtype}", need)
            continue
        chunk = min(cube_chunk, n_sub)
        _, sub_first = timed_run(
            lambda dtype=dtype, chunk=chunk, sub=sub: run_on(
                gpu, sub, dtype=dtype, chunk_size=chunk, protocol=protocol
            )
        )
        _, sub_steady = timed_run(
            lambda dtype=dtype, chunk=chunk, sub=sub: run_on(
                gpu, sub, dtype=dtype, chunk_size=chunk, protocol=protocol
            )
        )
        chunks_sub = math.ceil(n_sub / chunk)
        chunks_cube = math.ceil(n_cube / chunk)
        projected = sub_steady / chunks_sub * chunks_cube
        timings.append(
            {
                "what": f"sub-cube ({n_sub_t02} T02 values)",
                "dtype": dtype,
                "points": n_sub,
                "chunk_size": chunk,
                "first_call_s": sub_first,
                "steady_s": sub_steady,
                "extrapolated": False,
            }
        )
        if projected < 0.8 * clock.left:
            _, full = timed_run(
                lambda dtype=dtype, chunk=chunk: run_on(
                    gpu, cube, dtype=dtype, chunk_size=chunk, protocol=protocol, progress=True
                )
            )
            timings.append(
                {
                    "what": "cube",
                    "dtype": dtype,
                    "points": n_cube,
                    "chunk_size": chunk,
                    "first_call_s": math.nan,
                    "steady_s": full,
                    "extrapolated": False,
                    "projected_s": projected,
                }
            )
        else:
            msg = (
                f"cube {dtype}: projected {projected:.0f} s exceeds the {clock.left:.0f} s "
                f"left; extrapolated from the sub-cube ({chunks_sub} of {chunks_cube} chunks)"
            )
            print(msg)
            out["skipped"].append(msg)
            timings.append(
                {
                    "what": "cube (EXTRAPOLATED from sub-cube)",
                    "dtype": dtype,
                    "points": n_cube,
                    "chunk_size": chunk,
                    "first_call_s": math.nan,
                    "steady_s": projected,
                    "extrapolated": True,
                }
            )
    out["timings"] = timings
    print(f"## 2-3. timings on {dev_name if have_gpu else 'the CPU (no GPU)'}")
    print(
        C.table(
            [
                "what",
                "dtype",
                "points",
                "chunk size",
                "first call [s]",
                "steady [s]",
                "extrapolated",
            ],
            [
                [
                    t["what"],
                    t["dtype"],
                    t["points"],
                    t["chunk_size"],
                    t["first_call_s"],
                    t["steady_s"],
                    t["extrapolated"],
                ]
                for t in timings
            ],
        )
    )
    out["total_s"] = clock.elapsed
    print(f"\ntotal {clock.elapsed:.0f} s (budget {args.budget:.0f} s)")
    path = args.json
    if path is None:
        path = (
            os.path.join(os.environ["OUT"], "gpu_check.json")
            if os.environ.get("OUT")
            else str(C.BUILD / "gpu_check.json")
        )
    C.save_json(path, out)


if __name__ == "__main__":
    main()
