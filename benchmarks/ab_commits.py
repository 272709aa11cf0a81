"""A/B of ``classify_grid()`` on the paper's section between two commits, in one run.

``classify_grid()`` with no arguments computes the paper's section (T02 = 19.62,
v0 = 0.1..4.0 x T01 = 0..50, 2040 points, full protocol, float64 defaults). This script
checks out the two commits as git worktrees in ``benchmarks/build/ab/`` (reused by later
runs; ``--cleanup`` removes them at the end) and measures them alternately in the same
run, so that both see the same machine and the same drift of its load:

- ``--repeats N`` rounds; each round runs A, then B, each in a **fresh subprocess** that
  imports the package from that commit's worktree (``PYTHONPATH=<worktree>``; the
  subprocess prints ``stickslip_jax.__file__``, and a wrong import is an error) with
  ``XLA_FLAGS=--xla_force_host_platform_device_count=<cores>`` as the main job runs;
- in each subprocess one warm-up call (compile + run), then ``--steady`` steady calls
  (default 3). Compile time = warm-up - median steady call. JAX's persistent
  compilation cache is the library's default unless ``--cache off``
  (``STICKSLIP_JAX_COMPILATION_CACHE=off`` in the subprocesses): then every warm-up
  compiles from scratch, as the first call ever on a machine does.

Reported per commit: first call and compile time (medians over rounds), the median
steady call (over all steady calls of all rounds) and its CPU time; the ratio B/A of
the median steady calls with its min / max over the rounds (the ratio of each round's
medians); the machine (CPU model, cores, load average before and after), the commits;
and whether the two commits' Datasets have identical ``amplitude`` and ``chaotic``
arrays (bit for bit, NaN equal to NaN; also same coordinates, i.e. the same section).
``--json`` writes all.

``--a`` / ``--b`` take any git revision, or ``WORKTREE``: the repository as it is now,
uncommitted changes included (no worktree: ``PYTHONPATH`` is the repository itself).
Default ``--a HEAD --b WORKTREE``: the uncommitted changes against the last commit.

Usage::

    python benchmarks/ab_commits.py                          # HEAD vs the working tree
    python benchmarks/ab_commits.py --a HEAD~1 --b HEAD --repeats 5 \\
        --json benchmarks/build/ab_commits.json
    python benchmarks/ab_commits.py --quick                  # ~100 points, 1 round (smoke)
    python benchmarks/ab_commits.py --a 880415a --b HEAD --indicators twin,maxima

``--quick``: a 10 x 11 sample of the section (``classify_grid(v0=..., T01=...,
T02=19.62)``, 110 points, full protocol) and one round (unless ``--repeats`` is given);
its numbers are not benchmarks.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import _common as C
import numpy as np

AB = C.BUILD / "ab"
WORKTREE = "WORKTREE"
#: The arrays compared between the two commits (and saved by every measurement).
COMPARED = ("amplitude", "chaotic")
SAVED = (*COMPARED, "status", "n_steps")
#: Also saved and compared when the run has them (``--indicators twin,maxima``).
OPTIONAL = ("n_maxima", "maxima", "maxima_time", "periodicity")


# --------------------------------------------------------------------------------------
# The measurement, in a fresh subprocess
# --------------------------------------------------------------------------------------


def child(args) -> None:
    """One measurement: import the package (from ``PYTHONPATH``), warm-up, steady calls."""
    t0 = time.perf_counter()
    import jax

    import stickslip_jax as ss

    import_s = time.perf_counter() - t0
    expected = Path(args.expect_package).resolve()
    got = Path(ss.__file__).resolve()
    if expected not in got.parents:
        raise SystemExit(f"imported {got}, expected the package under {expected}")
    grid = json.loads(args.grid)
    indicators = grid.pop("indicators", None)
    kwargs = {k: np.asarray(v) if isinstance(v, list) else v for k, v in grid.items()}
    if indicators:
        kwargs["indicators"] = tuple(indicators)

    def call():
        return ss.classify_grid(**kwargs)

    _, first_wall, first_cpu = C.timed(call)
    walls, cpus = [], []
    ds = None
    for _ in range(args.steady):
        ds, w, c = C.timed(call)
        walls.append(w)
        cpus.append(c)
    assert ds is not None
    np.savez(
        args.save,
        dims=np.asarray(ds.amplitude.dims),
        v0=ds.v0.values,
        T01=ds.T01.values,
        **{k: ds[k].values for k in (*SAVED, *OPTIONAL) if k in ds},
    )
    print(
        json.dumps(
            {
                "package_file": str(got),
                "version": ss.__version__,
                "jax": jax.__version__,
                "devices": [str(d) for d in jax.devices()],
                "import_s": import_s,
                "first_call_wall_s": first_wall,
                "first_call_cpu_s": first_cpu,
                "steady_wall_s": walls,
                "steady_cpu_s": cpus,
                "points": int(ds.n_steps.size),
                "chunk_size": int(ds.attrs.get("chunk_size", -1)),
                "mean_n_steps": float(np.mean(ds.n_steps.values)),
                "peak_rss_mib": C.peak_rss_mib(),
            }
        )
    )


# --------------------------------------------------------------------------------------
# Commits and worktrees
# --------------------------------------------------------------------------------------


def git(*argv, cwd=C.REPO) -> str:
    return subprocess.run(
        ["git", *argv], cwd=cwd, capture_output=True, text=True, check=True
    ).stdout.strip()


def prepare(rev: str) -> dict:
    """The checkout of ``rev``: a worktree under ``benchmarks/build/ab/`` (created or
    reused), or the repository itself for ``WORKTREE``."""
    if rev == WORKTREE:
        head = git("rev-parse", "HEAD")
        changes = C.library_changes()
        return {
            "rev": rev,
            "commit": head + ("+uncommitted" if changes != "none" else ""),
            "subject": f"the working tree (on {head[:7]} {git('log', '-1', '--format=%s')})",
            "uncommitted_library_changes": changes,
            "path": str(C.REPO),
        }
    sha = git("rev-parse", "--verify", f"{rev}^{{commit}}")
    path = AB / sha[:12]
    created = not path.exists()
    if not created:
        try:
            ok = git("rev-parse", "HEAD", cwd=path) == sha
        except (OSError, subprocess.CalledProcessError):
            ok = False
        if not ok:
            raise SystemExit(f"{path} exists and is not a worktree at {sha}; remove it first")
    else:
        AB.mkdir(parents=True, exist_ok=True)
        git("worktree", "add", "--detach", str(path), sha)
    return {
        "rev": rev,
        "commit": sha,
        "subject": git("log", "-1", "--format=%s", sha),
        "path": str(path),
        "created_worktree": created,
    }


def cleanup(checkouts) -> None:
    for c in checkouts:
        if c["rev"] != WORKTREE and Path(c["path"]).exists():
            git("worktree", "remove", "--force", c["path"])
            print(f"removed worktree {c['path']}")


# --------------------------------------------------------------------------------------
# The A/B
# --------------------------------------------------------------------------------------


def quick_grid() -> dict:
    """A 10 x 11 sample of the section (every 4th v0, every 5th T01), 110 points."""
    v0 = np.round(np.arange(1, 41) * 0.1, 10)[::4]
    t01 = np.arange(0.0, 51.0)[::5]
    return {"v0": v0.tolist(), "T01": t01.tolist(), "T02": 19.62}


def measure(checkout: dict, grid: dict, steady: int, save: Path, devices: int, cache: str) -> dict:
    flags = os.environ.get("XLA_FLAGS", "")
    flags = " ".join(f for f in flags.split() if "xla_force_host_platform_device_count" not in f)
    env = {
        **os.environ,
        "PYTHONPATH": checkout["path"],
        "XLA_FLAGS": f"{flags} --xla_force_host_platform_device_count={devices}".strip(),
    }
    if cache == "off":
        env["STICKSLIP_JAX_COMPILATION_CACHE"] = "off"
    cmd = [
        sys.executable,
        str(Path(__file__).resolve()),
        "--child",
        "--grid",
        json.dumps(grid),
        "--steady",
        str(steady),
        "--save",
        str(save),
        "--expect-package",
        str(Path(checkout["path"]) / "stickslip_jax"),
    ]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=checkout["path"], env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr)
        raise SystemExit(f"measurement of {checkout['rev']} failed (exit {proc.returncode})")
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    rec["process_wall_s"] = time.perf_counter() - t0
    rec["steady_median_s"] = statistics.median(rec["steady_wall_s"])
    rec["compile_s"] = rec["first_call_wall_s"] - rec["steady_median_s"]
    rec["xla_flags"] = env["XLA_FLAGS"]
    return rec


def compare(path_a: Path, path_b: Path) -> dict:
    a, b = np.load(path_a), np.load(path_b)
    out = {
        "same_section": bool(
            a["dims"].tolist() == b["dims"].tolist()
            and np.array_equal(a["v0"], b["v0"])
            and np.array_equal(a["T01"], b["T01"])
        )
    }
    for k in (*COMPARED, "status", "n_steps", *(k for k in OPTIONAL if k in a.files)):
        x, y = a[k], b[k]
        same = x.shape == y.shape and np.array_equal(x, y, equal_nan=True)
        rec = {"identical": bool(same)}
        if not same and x.shape == y.shape:
            equal = x == y
            if x.dtype.kind == "f":
                equal |= np.isnan(x) & np.isnan(y)
            differ = ~equal
            rec["values_differing"] = int(differ.sum())
            rec["values"] = int(x.size)
            if x.dtype.kind == "f":
                with np.errstate(invalid="ignore", divide="ignore"):
                    rel = np.abs(y / x - 1)[differ]
                rec["max_rel_diff"] = float(np.nanmax(rel)) if np.isfinite(rel).any() else None
        elif not same:
            rec["shapes"] = [list(x.shape), list(y.shape)]
        out[k] = rec
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--a", default="HEAD", help="git revision, or WORKTREE (default HEAD)")
    p.add_argument("--b", default=WORKTREE, help="git revision, or WORKTREE (default)")
    p.add_argument(
        "--repeats", type=int, default=None, help="rounds of A, B (default 3, --quick 1)"
    )
    p.add_argument("--steady", type=int, default=3, help="steady calls per measurement")
    p.add_argument("--devices", type=int, default=None, help="XLA host devices (default: cores)")
    p.add_argument(
        "--cache",
        choices=["default", "off"],
        default="default",
        help="JAX's persistent compilation cache in the measured processes: the library's "
        "default, or off (STICKSLIP_JAX_COMPILATION_CACHE=off: every first call compiles)",
    )
    p.add_argument("--quick", action="store_true", help="110-point sample, 1 round (smoke)")
    p.add_argument(
        "--indicators", default=None, help="comma-separated indicators (default: the twin test)"
    )
    p.add_argument("--cleanup", action="store_true", help="remove the worktrees at the end")
    p.add_argument("--json", default=None, help="write all results to this JSON file")
    # internal: the measurement subprocess
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--grid", default="{}", help=argparse.SUPPRESS)
    p.add_argument("--save", default=None, help=argparse.SUPPRESS)
    p.add_argument("--expect-package", default=None, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        child(args)
        return 0
    if args.repeats is None:
        args.repeats = 1 if args.quick else 3
    devices = args.devices or C.usable_cores()
    grid = quick_grid() if args.quick else {}
    if args.indicators:
        grid["indicators"] = args.indicators.split(",")

    checkouts = {"A": prepare(args.a), "B": prepare(args.b)}
    if checkouts["A"]["path"] == checkouts["B"]["path"]:
        print("note: A and B are the same checkout (an A/A run)")
    info = {
        "benchmark": "ab_commits",
        "cpu_model": C.cpu_model(),
        "cores": C.usable_cores(),
        "platform": platform.platform(),
        "load_average_1_5_15_at_start": [round(x, 2) for x in os.getloadavg()],
        **C.versions(),
        "xla_host_devices": devices,
        "grid": "quick 10 x 11 sample of the section (110 points), full protocol"
        if args.quick
        else "classify_grid(): the section T02=19.62, v0=0.1..4.0 x T01=0..50 (2040 points)",
        "indicators": args.indicators or "twin",
        "rounds": args.repeats,
        "steady_calls_per_measurement": args.steady,
        "compilation_cache": args.cache,
        **{f"{k}_{f}": v[f] for k, v in checkouts.items() for f in ("rev", "commit", "subject")},
    }
    if "uncommitted_library_changes" in checkouts["B"]:
        info["B_uncommitted_library_changes"] = checkouts["B"]["uncommitted_library_changes"]
    C.print_info(info)

    out_dir = AB / "out"
    out_dir.mkdir(parents=True, exist_ok=True)
    runs: dict[str, list[dict]] = {"A": [], "B": []}
    for r in range(args.repeats):
        for label in ("A", "B"):
            save = out_dir / f"{label}_round{r}.npz"
            rec = measure(checkouts[label], grid, args.steady, save, devices, args.cache)
            rec["round"] = r
            runs[label].append(rec)
            print(
                f"  round {r + 1}/{args.repeats} {label} ({checkouts[label]['rev']}): "
                f"compile {rec['compile_s']:.1f} s, steady "
                + ", ".join(f"{x:.2f}" for x in rec["steady_wall_s"])
                + f" s  [{rec['package_file']}]",
                flush=True,
            )
    info["load_average_1_5_15_at_end"] = [round(x, 2) for x in os.getloadavg()]

    summary = {}
    for label, recs in runs.items():
        walls = [w for rec in recs for w in rec["steady_wall_s"]]
        cpus = [c for rec in recs for c in rec["steady_cpu_s"]]
        summary[label] = {
            "compile_s_median": statistics.median(rec["compile_s"] for rec in recs),
            "first_call_s_median": statistics.median(rec["first_call_wall_s"] for rec in recs),
            "steady_median_s": statistics.median(walls),
            "steady_cpu_median_s": statistics.median(cpus),
            "steady_min_s": min(walls),
            "round_medians_s": [rec["steady_median_s"] for rec in recs],
            "points": recs[0]["points"],
            "chunk_size": recs[0]["chunk_size"],
            "mean_n_steps": recs[0]["mean_n_steps"],
            "package_file": recs[0]["package_file"],
            "devices": len(recs[0]["devices"]),
        }
    round_ratios = [
        b["steady_median_s"] / a["steady_median_s"]
        for a, b in zip(runs["A"], runs["B"], strict=True)
    ]
    ratio = summary["B"]["steady_median_s"] / summary["A"]["steady_median_s"]
    agreement = compare(out_dir / "A_round0.npz", out_dir / "B_round0.npz")
    repeatable = {
        label: all(
            compare(out_dir / f"{label}_round0.npz", out_dir / f"{label}_round{r}.npz")[k][
                "identical"
            ]
            for r in range(1, args.repeats)
            for k in COMPARED
        )
        for label in runs
    }

    rows = []
    for label in ("A", "B"):
        s, c = summary[label], checkouts[label]
        rows.append(
            [
                label,
                c["rev"],
                c["commit"][:12] + ("+" if c["commit"].endswith("uncommitted") else ""),
                s["points"],
                s["devices"],
                s["first_call_s_median"],
                s["compile_s_median"],
                s["steady_median_s"],
                s["steady_cpu_median_s"],
                ", ".join(f"{x:.2f}" for x in s["round_medians_s"]),
                1e3 * s["steady_median_s"] / s["points"],
            ]
        )
    print()
    print(f"## classify_grid on {summary['A']['points']} points: {args.repeats} round(s) of A, B")
    print(
        C.table(
            [
                "",
                "rev",
                "commit",
                "points",
                "devices",
                f"first call [s] (cache {args.cache})",
                "compile [s]",
                f"steady median [s] ({args.steady} x {args.repeats})",
                "steady CPU [s]",
                "round medians [s]",
                "per point [ms]",
            ],
            rows,
        )
    )
    print()
    same = all(agreement[k]["identical"] for k in COMPARED)
    print(
        C.table(
            ["quantity", "value"],
            [
                [
                    "ratio B/A of the median steady call (min / max over rounds)",
                    f"{ratio:.3f} ({min(round_ratios):.3f} / {max(round_ratios):.3f})",
                ],
                [
                    "ratio B/A of the compile time",
                    summary["B"]["compile_s_median"] / summary["A"]["compile_s_median"],
                ],
                [
                    "same section (dims and coordinates)",
                    "yes" if agreement["same_section"] else "NO",
                ],
                *[
                    [f"`{k}` identical A vs B", "yes" if agreement[k]["identical"] else "NO"]
                    for k in COMPARED
                ],
                *[
                    [f"`{k}` identical A vs B (not required)", "yes" if rec["identical"] else "no"]
                    for k, rec in agreement.items()
                    if k in ("status", "n_steps", *OPTIONAL)
                ],
                [
                    "each commit's arrays identical over its rounds",
                    ", ".join(f"{k} {'yes' if v else 'NO'}" for k, v in repeatable.items())
                    if args.repeats > 1
                    else "(one round)",
                ],
                [
                    "load average at start / end",
                    f"{info['load_average_1_5_15_at_start']} / "
                    f"{info['load_average_1_5_15_at_end']}",
                ],
            ],
        )
    )
    for k in COMPARED:
        if not agreement[k]["identical"]:
            print(f"  {k}: {agreement[k]}")
    print(f"\nA and B {'compute IDENTICAL' if same else 'DIFFER in'} amplitude and chaotic.")
    C.save_json(
        args.json,
        {
            "info": info,
            "checkouts": checkouts,
            "runs": runs,
            "summary": summary,
            "ratio_b_over_a": ratio,
            "round_ratios_b_over_a": round_ratios,
            "agreement": agreement,
            "repeatable_over_rounds": repeatable,
        },
    )
    if args.cleanup:
        cleanup(checkouts.values())
    return 0


if __name__ == "__main__":
    sys.exit(main())
