"""Performance experiments for issue 3: measured variants, no library change.

Each variant runs the same subset of the section (every 4th v0 x all T01 = 510 points,
one chunk, full protocol; ``--full-section``: all 2040 points; ``--chunk-size N``: chunks
of N points) through ``classify_grid`` and reports its time, steps and agreement with
the baseline (chaotic flags, amplitudes at regular points). XLA options are measured by
running the script twice, with and without ``XLA_FLAGS`` (recorded in the output).
Variants:

- ``baseline``: ``classify_grid`` as it is (since the straight-line step landed in the
  library: straight-line stages with one ``tensordot`` per linear combination, on the
  positions and velocities with the stick flags frozen over the step).
- ``diffrax_loop``: ``solver=DiffraxLoopTsit5()``, a ``diffrax.Tsit5`` subclass whose
  ``step`` just calls diffrax's; overriding ``step`` makes the library use it as it is,
  i.e. diffrax's generic stage ``while_loop`` (the library's step before the change).
- ``unrolled``: ``solver=UnrolledTsit5()``, a drop-in ``diffrax.Tsit5`` subclass whose
  ``step`` evaluates the 7 stages in straight-line code (Python-unrolled) with chains of
  scalar multiply-adds (the variant measured before the library's straight-line step;
  its results depend on the lane count of the batch, see RESULTS.md) instead of
  diffrax's stage ``while_loop`` with its stage buffers; same tableau, error estimate,
  FSAL (first stage re-evaluated when ``first_step`` or ``made_jump``; it returns
  ``first_step`` as an array, so the library's FSAL reset after a projection applies).
- ``float32``: ``dtype="float32"`` with its default tolerances (1e-6) and band (1e-3).
- ``2 devices``: the subset split in two halves run concurrently on two XLA CPU
  devices (``--xla_force_host_platform_device_count=2``, in a subprocess), to use the
  second core; compared with the same two halves run one after the other.

Usage::

    python benchmarks/experiments.py                       # all variants
    python benchmarks/experiments.py --only unrolled --reps 3
    python benchmarks/experiments.py --quick
    python benchmarks/experiments.py --only baseline,unrolled --full-section --chunk-size 256
    XLA_FLAGS=--xla_cpu_experimental_ynn_fusion_type=-LIBRARY_FUSION_TYPE_REDUCE \
        python benchmarks/experiments.py --only baseline,unrolled --full-section --chunk-size 256
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import _common as C
import numpy as np


def make_unrolled_tsit5():
    """``UnrolledTsit5``: diffrax's Tsit5 with its step written out stage by stage."""
    import diffrax
    import equinox.internal as eqxi
    import jax
    import jax.numpy as jnp
    import jax.tree_util as jtu

    tab = diffrax.Tsit5.tableau
    a_lower = [tuple(float(x) for x in row) for row in tab.a_lower]
    c = [float(x) for x in tab.c]
    b_err = [float(x) for x in tab.b_error]

    def lin(y0, coeffs, ks):
        """``y0 + sum_j coeffs[j] * ks[j]`` leaf by leaf (``y0`` may be None)."""

        def leaf(y, *k):
            acc = coeffs[0] * k[0]
            for cj, kj in zip(coeffs[1:], k[1:], strict=True):
                acc = acc + cj * kj
            return acc if y is None else y + acc

        if y0 is None:
            return jtu.tree_map(lambda *k: leaf(None, *k), *ks)
        return jtu.tree_map(leaf, y0, *ks)

    class UnrolledTsit5(diffrax.Tsit5):
        def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
            first_step, f_cached = solver_state
            control = terms.contr(t0, t1)
            dt = t1 - t0

            def f(t, y):
                return terms.vf(t, y, args)

            def k_of(fv):
                return terms.prod(fv, control)

            need = jnp.asarray(first_step) | jnp.asarray(made_jump)
            f0 = jax.lax.cond(
                eqxi.unvmap_any(need),
                lambda: jtu.tree_map(lambda a, b: jnp.where(need, a, b), f(t0, y0), f_cached),
                lambda: f_cached,
            )
            ks = [k_of(f0)]
            yi = y0
            fi = f0
            for i, row in enumerate(a_lower):
                yi = lin(y0, row, ks)
                fi = f(t0 + c[i] * dt, yi)
                ks.append(k_of(fi))
            y1 = yi  # the last row of a_lower is b_sol (ssal); fi = f(t1, y1)
            y_error = lin(None, b_err, ks)
            k = jtu.tree_map(lambda *x: jnp.stack(x), *ks)
            dense_info = dict(y0=y0, y1=y1, k=k)
            return y1, y_error, dense_info, (jnp.asarray(False), fi), diffrax.RESULTS.successful

    return UnrolledTsit5()


def make_diffrax_loop_tsit5():
    """``DiffraxLoopTsit5``: diffrax's Tsit5 through its own generic stage loop."""
    import diffrax

    class DiffraxLoopTsit5(diffrax.Tsit5):
        def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
            return super().step(terms, t0, t1, y0, args, solver_state, made_jump)

    return DiffraxLoopTsit5()


FULL_SECTION = False  # --full-section: all 2040 points instead of the 510-point subset
CHUNK_SIZE = None  # --chunk-size: points per chunk (default: the whole subset, one chunk)


def subset_axes(quick: bool):
    import stickslip_jax as ss

    v0, t01 = ss.paper_axis("v0"), ss.paper_axis("T01")
    if quick:
        return v0[::10], t01[::10]
    if FULL_SECTION:
        return v0, t01
    return v0[::4], t01


def run_variant(name: str, quick: bool, reps: int) -> dict:
    import stickslip_jax as ss

    v0, t01 = subset_axes(quick)
    kw = dict(v0=v0, T01=t01, T02=ss.PAPER_SECTION_T02, chunk_size=CHUNK_SIZE or v0.size * t01.size)
    if quick:
        kw.update(t_end=30.0, t_transient=15.0)
    if name == "unrolled":
        kw["solver"] = make_unrolled_tsit5()
    elif name == "diffrax_loop":
        kw["solver"] = make_diffrax_loop_tsit5()
    elif name == "float32":
        kw["dtype"] = "float32"
    elif name != "baseline":
        raise ValueError(name)
    ds, first, _ = C.timed(lambda: ss.classify_grid(**kw))
    ds, t = C.repeat(lambda: ss.classify_grid(**kw), reps)
    return {"ds": ds, "first_call_s": first, "steady": t}


def agreement(ds, base) -> dict:
    ok = (ds.status.values == 0) & (base.status.values == 0)
    ch, chb = ds.chaotic.values, base.chaotic.values
    regular = ok & (ch.max(-1) == 0) & (chb.max(-1) == 0)
    rel = np.abs(ds.amplitude.values[regular] / base.amplitude.values[regular] - 1)
    return {
        "chaotic_equal": f"{int((ch == chb)[ok].all(-1).sum())}/{int(ok.sum())}",
        "max_rel_amp_regular": float(rel.max()) if rel.size else float("nan"),
        "steps_ratio": float(ds.n_steps.values.sum() / base.n_steps.values.sum()),
    }


def two_device_child(quick: bool, reps: int) -> None:
    """Run in a subprocess with 2 host devices: halves sequential vs concurrent."""
    import time

    import jax

    import stickslip_jax as ss
    from stickslip_jax import models
    from stickslip_jax.sweep import chunk_values, make_grid

    devs = jax.devices("cpu")
    v0, t01 = subset_axes(quick)
    grid = make_grid(models.TwoMassBelt(), {"v0": v0, "T01": t01, "T02": ss.PAPER_SECTION_T02})
    dt = np.dtype("float64")
    n = grid.size
    half = (n + 1) // 2
    t_end, t_tr = (30.0, 15.0) if quick else (120.0, 60.0)
    classify_batch = C.classify_batch()
    with jax.enable_x64(True):
        context = C.sweep_context(dtype=dt, t_end=t_end, t_transient=t_tr)
        chunks = [
            chunk_values(grid.points, 0, half, half, dt),
            chunk_values(grid.points, half, n, half, dt),
        ]

        def put(tree, d):  # arrays only: Python scalars stay static for filter_jit
            return jax.tree_util.tree_map(
                lambda x: jax.device_put(x, d) if isinstance(x, jax.Array) else x, tree
            )

        devs2 = [devs[k % len(devs)] for k in range(2)]
        placed = [
            (put(ch, d), *(put(c, d) for c in context)) for ch, d in zip(chunks, devs2, strict=True)
        ]

        def sequential():
            return [jax.block_until_ready(classify_batch(*p)) for p in placed]

        def concurrent():
            return jax.block_until_ready([classify_batch(*p) for p in placed])

        t0 = time.perf_counter()
        concurrent()  # compile on both devices
        first = time.perf_counter() - t0
        res = {"devices": [str(d) for d in devs], "first_call_s": first}
        for name, fn in (("sequential", sequential), ("concurrent", concurrent)):
            _, t = C.repeat(fn, reps)
            res[name] = t.as_dict()
    print(json.dumps(res))


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--only", default="baseline,diffrax_loop,unrolled,float32,2devices")
    ap.add_argument("--full-section", action="store_true", help="all 2040 section points")
    ap.add_argument("--chunk-size", type=int, default=None, help="default: one chunk")
    ap.add_argument("--json", default=None)
    ap.add_argument("--two-device-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    global FULL_SECTION, CHUNK_SIZE
    FULL_SECTION, CHUNK_SIZE = args.full_section, args.chunk_size
    if args.two_device_child:
        two_device_child(args.quick, args.reps)
        return
    v0, t01 = subset_axes(args.quick)
    info = C.machine_info(
        benchmark="experiments",
        points=int(v0.size * t01.size),
        subset="quick"
        if args.quick
        else "the section (2040 points)"
        if args.full_section
        else "every 4th v0 x all T01 of the section",
        chunk_size=args.chunk_size or "one chunk",
        xla_flags=os.environ.get("XLA_FLAGS", ""),
    )
    C.print_info(info)
    only = args.only.split(",")
    out, rows = {"info": info}, []
    base = None
    for name in [v for v in ("baseline", "diffrax_loop", "unrolled", "float32") if v in only]:
        r = run_variant(name, args.quick, args.reps)
        if name == "baseline":
            base = r["ds"]
        ag = agreement(r["ds"], base) if base is not None else {}
        out[name] = {
            "first_call_s": r["first_call_s"],
            "steady": r["steady"].as_dict(),
            "mean_n_steps": float(r["ds"].n_steps.values.mean()),
            **ag,
        }
        rows.append(
            [
                name,
                r["first_call_s"],
                r["steady"].median,
                r["steady"].median_cpu,
                float(r["ds"].n_steps.values.mean()),
                ag.get("chaotic_equal", ""),
                ag.get("max_rel_amp_regular", ""),
                ag.get("steps_ratio", ""),
            ]
        )
        print(f"  {name}: {r['steady'].median:.2f} s", flush=True)
    if rows:
        print(
            f"## variants on {info['points']} points (chunk size {info['chunk_size']}), "
            f"median of {args.reps}"
        )
        print(
            C.table(
                [
                    "variant",
                    "first call [s]",
                    "steady [s]",
                    "CPU [s]",
                    "mean n_steps",
                    "chaotic equal to baseline",
                    "max rel. amplitude diff (regular)",
                    "steps / baseline",
                ],
                rows,
            )
        )
        print()
    if "2devices" in only:
        env = {
            **os.environ,
            "XLA_FLAGS": (
                os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
            ).strip(),
        }
        cmd = [sys.executable, __file__, "--two-device-child", "--reps", str(args.reps)]
        if args.quick:
            cmd.append("--quick")
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
        res = json.loads(proc.stdout.strip().splitlines()[-1])
        out["two_devices"] = res
        print("## two XLA CPU devices, the subset in two halves")
        print(
            C.table(
                ["mode", "median [s]", "CPU [s]"],
                [
                    [
                        "sequential (one device after the other)",
                        res["sequential"]["median_wall_s"],
                        res["sequential"]["median_cpu_s"],
                    ],
                    [
                        "concurrent (both devices at once)",
                        res["concurrent"]["median_wall_s"],
                        res["concurrent"]["median_cpu_s"],
                    ],
                ],
            )
        )
        print()
    C.save_json(args.json, out)


if __name__ == "__main__":
    main()
