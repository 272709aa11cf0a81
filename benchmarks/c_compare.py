"""Benchmark 3 of issue 3: the compiled C reference vs classify_grid on the section.

``c_reference/stickslip.c`` is the library's algorithm (Tsit5 with diffrax's tableau and
error estimate, diffrax's integral PID controller and step clipping, the sticking
projection with FSAL reset, Hermite-extrema monitors, two solves per point) in plain C.
This script builds it with the system compiler (``cc -O3 -march=native``; a second
build with ``-fopenmp`` for the 2-core run) into ``benchmarks/build/`` (git-ignored),
runs it over the 2040 points of the section on one core (median of ``--reps``) and with
OpenMP on all cores, and compares its results with ``classify_grid``'s Dataset:
steps per point, chaotic flags, stick classes and amplitudes.

The C code can also reproduce the library's current FSAL behaviour (``--stale-fsal``:
the first stage after a projection is not re-evaluated, see README); both variants are
compared, so the comparison separates "same algorithm" from "same bug".

Usage::

    python benchmarks/c_compare.py                                  # runs classify_grid too
    python benchmarks/c_compare.py --jax-npz benchmarks/build/section.npz \\
        --section-json benchmarks/build/section.json                # reuse section.py's run
    python benchmarks/c_compare.py --quick                          # C only, 1 rep
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess

import _common as C
import numpy as np

SOURCE = C.HERE / "c_reference" / "stickslip.c"
FLAGS = ["-O3", "-march=native"]
COLUMNS = (
    "v0 T01 T02 status n_steps n_nominal n_twin A1 A2 D1 D2 chaotic1 chaotic2 "
    "max_stick1 max_stick2 count1 count2 fraction1 fraction2 class1 class2 brief1 brief2 "
    "attempts_nominal attempts_twin"
).split()


def compiler() -> str:
    cc = os.environ.get("CC", "cc")
    if shutil.which(cc) is None:
        raise OSError(f"no C compiler `{cc}` on PATH (set CC)")
    return cc


def build(openmp: bool = False) -> os.PathLike:
    """Compile the reference (if the source is newer than the binary); return its path."""
    C.BUILD.mkdir(parents=True, exist_ok=True)
    exe = C.BUILD / ("stickslip_omp" if openmp else "stickslip")
    if exe.exists() and exe.stat().st_mtime >= SOURCE.stat().st_mtime:
        return exe
    cmd = [
        compiler(),
        *FLAGS,
        *(["-fopenmp"] if openmp else []),
        "-o",
        str(exe),
        str(SOURCE),
        "-lm",
    ]
    subprocess.run(cmd, check=True)
    return exe


def compiler_version() -> str:
    try:
        out = subprocess.run([compiler(), "--version"], capture_output=True, text=True)
        return out.stdout.splitlines()[0]
    except (OSError, IndexError):
        return "unknown"


def run_c(exe, out_name: str, *, reps: int, threads: int = 1, extra=()) -> dict:
    out = C.BUILD / out_name
    env = {**os.environ, "OMP_NUM_THREADS": str(threads)}
    proc = subprocess.run(
        [str(exe), str(out), "--reps", str(reps), *extra],
        capture_output=True,
        text=True,
        check=True,
        env=env,
    )
    f = proc.stdout.split()
    table = np.loadtxt(out)
    return {
        "wall_s": float(f[1]),
        "min_wall_s": float(f[3]),
        "cpu_s": float(f[5]),
        "reps": reps,
        "threads": int(f[9]),
        "data": {c: table[:, i] for i, c in enumerate(COLUMNS)},
    }


def _stick_class(count, longest):
    """``indicators.classify_point``'s stick class from the count and longest interval."""
    from stickslip_jax.indicators import STICK_CLASS_EDGES

    longest = np.nan_to_num(np.asarray(longest, dtype=np.float64), nan=-1.0)
    cls = 1 + sum((longest >= e).astype(int) for e in STICK_CLASS_EDGES)
    return np.where(np.asarray(count) > 0, cls, 0)


def jax_dataset(args):
    """classify_grid's section results, flattened in C order (v0 slowest)."""
    if args.jax_npz:
        d = np.load(args.jax_npz)
        flat = {k: d[k].reshape(d["n_steps"].size, -1) for k in d.files if k not in ("v0", "T01")}
        flat = {k: (v[:, 0] if v.shape[1] == 1 else v) for k, v in flat.items()}
        if "stick_class" not in flat:  # older section.py npz: rebuild it as classify_point does
            flat["stick_class"] = _stick_class(flat["stick_count"], flat["max_stick_time"])
        return flat, None
    import stickslip_jax as ss

    ss.classify_grid()  # compile + warm-up
    ds, w, c = C.timed(ss.classify_grid)
    n = ds.n_steps.size
    flat = {
        k: ds[k].values.reshape(n, -1)
        for k in (
            "n_steps",
            "amplitude",
            "divergence",
            "chaotic",
            "status",
            "stick_class",
            "max_stick_time",
        )
    }
    return {k: (v[:, 0] if v.shape[1] == 1 else v) for k, v in flat.items()}, {
        "wall_s": w,
        "cpu_s": c,
    }


def compare(c: dict, j: dict) -> dict:
    """Agreement of a C run with the JAX Dataset (flattened, same point order)."""
    cd = c["data"]
    ok = (cd["status"] == 0) & (j["status"] == 0)
    c_ch = np.stack([cd["chaotic1"], cd["chaotic2"]], 1).astype(int)
    j_ch = j["chaotic"].astype(int)
    c_regular = ok & (c_ch.max(1) == 0)
    both_regular = c_regular & (j_ch.max(1) == 0)
    amp_c = np.stack([cd["A1"], cd["A2"]], 1)
    rel = np.abs(j["amplitude"][both_regular] / amp_c[both_regular] - 1)
    ratio = j["n_steps"][ok] / cd["n_steps"][ok]
    cls_c = np.stack([cd["class1"], cd["class2"]], 1).astype(int)
    return {
        "points_ok_both": int(ok.sum()),
        "n_steps_total_jax_over_c": float(j["n_steps"][ok].sum() / cd["n_steps"][ok].sum()),
        "n_steps_ratio_median": float(np.median(ratio)),
        "n_steps_ratio_p05_p95": [float(np.percentile(ratio, 5)), float(np.percentile(ratio, 95))],
        "chaotic_flags_equal_all": f"{int((c_ch == j_ch)[ok].all(1).sum())}/{int(ok.sum())}",
        "c_regular_points": int(c_regular.sum()),
        "chaotic_flags_equal_on_c_regular": f"{int((c_ch == j_ch)[c_regular].all(1).sum())}/"
        f"{int(c_regular.sum())}",
        "stick_class_equal_on_both_regular": (
            f"{int((cls_c == j['stick_class'])[both_regular].all(1).sum())}/"
            f"{int(both_regular.sum())}"
        ),
        "amplitude_rel_diff_both_regular_median": float(np.median(rel)) if rel.size else np.nan,
        "amplitude_rel_diff_both_regular_p99": float(np.percentile(rel, 99))
        if rel.size
        else np.nan,
        "amplitude_rel_diff_both_regular_max": float(rel.max()) if rel.size else np.nan,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="C only, one repetition")
    ap.add_argument("--jax-npz", default=None, help="section.py --save-dataset output")
    ap.add_argument("--section-json", default=None, help="section.py --json output (timings)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    reps = 1 if args.quick else args.reps
    info = C.machine_info(
        benchmark="c_compare",
        compiler=compiler_version(),
        flags=" ".join(FLAGS),
        dtype="float64",
        rtol=1e-8,
        atol=1e-8,
        band=1e-5,
    )
    C.print_info(info)
    exe, exe_omp = build(), build(openmp=True)
    cores = C.usable_cores()
    runs = {
        "C, 1 core": run_c(exe, "c_section.txt", reps=reps),
        f"C, OpenMP {cores} threads": run_c(exe_omp, "c_section_omp.txt", reps=reps, threads=cores),
        "C, 1 core, --stale-fsal (library's FSAL behaviour)": run_c(
            exe, "c_section_stale.txt", reps=reps, extra=("--stale-fsal",)
        ),
    }
    rows = []
    for name, r in runs.items():
        d = r["data"]
        att = d["attempts_nominal"] + d["attempts_twin"]
        rows.append(
            [
                name,
                r["wall_s"],
                r["cpu_s"],
                d["n_steps"].mean(),
                att.mean(),
                1 - d["n_steps"].sum() / att.sum(),
                1e9 * r["cpu_s"] / att.sum(),
            ]
        )
    print(f"## C reference on the section (2040 points), median of {reps}")
    print(
        C.table(
            [
                "run",
                "wall [s]",
                "CPU [s]",
                "mean n_steps (accepted)",
                "mean attempts",
                "rejected fraction",
                "CPU per attempt [ns]",
            ],
            rows,
        )
    )
    print()
    out = {
        "info": info,
        "runs": {k: {kk: vv for kk, vv in v.items() if kk != "data"} for k, v in runs.items()},
    }
    if args.quick:
        C.save_json(args.json, out)
        return
    j, jt = jax_dataset(args)
    if jt is None and args.section_json:
        with open(args.section_json) as f:
            main_ = json.load(f)["main"]
        jt = {"wall_s": main_["steady"]["median_wall_s"], "cpu_s": main_["steady"]["median_cpu_s"]}
    comp = {name: compare(r, j) for name, r in runs.items() if "OpenMP" not in name}
    out["compare"] = comp
    keys = list(next(iter(comp.values())))
    print("## classify_grid vs C, same 2040 points")
    print(C.table(["quantity", *comp], [[k, *(comp[n][k] for n in comp)] for k in keys]))
    print()
    if jt:
        c1 = runs["C, 1 core"]
        out["jax_section"] = jt
        out["ratio_jax_over_c_1core_wall"] = jt["wall_s"] / c1["wall_s"]
        out["ratio_jax_over_c_1core_cpu"] = jt["cpu_s"] / c1["cpu_s"]
        print(
            C.table(
                ["quantity", "value"],
                [
                    [
                        "classify_grid section [s] (wall / CPU)",
                        f"{jt['wall_s']:.2f} / {jt['cpu_s']:.2f}",
                    ],
                    ["C 1 core [s] (wall / CPU)", f"{c1['wall_s']:.2f} / {c1['cpu_s']:.2f}"],
                    ["classify_grid / C (wall)", jt["wall_s"] / c1["wall_s"]],
                    ["classify_grid / C (CPU)", jt["cpu_s"] / c1["cpu_s"]],
                    [
                        "target (at most 2x)",
                        "MET" if jt["wall_s"] <= 2 * c1["wall_s"] else "NOT MET",
                    ],
                ],
            )
        )
    C.save_json(args.json, out)


if __name__ == "__main__":
    main()
