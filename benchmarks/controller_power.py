"""A candidate measured, not in the library: the step-size controller's power as
``exp(log)`` instead of libm's ``pow`` (issue 13; benchmarks/RESULTS.md, section AH).

diffrax's ``PIDController`` computes its factor as ``(1 / e) ** (1 / 5)`` once per lane
and step; XLA's CPU backend compiles that power to a call of libm's scalar ``pow`` per
lane. ``exp(log(1 / e) / 5)`` is XLA's own vectorised ``exp`` and ``log`` instead,
within an ulp of ``pow``. This script measures what that would change, with the library
as it is:

- ``--repeats N`` rounds of ``classify_grid()`` on the paper's section (2040 points,
  full protocol, both cores as the main job runs), each round one fresh subprocess with
  the library as it is (``pow``) and one with the power replaced (``exp_log``: diffrax's
  ``PIDController.adapt_step_size`` recompiled from its own source with that one
  expression substituted, at import, before anything is traced), alternating which
  runs first; in each subprocess one warm-up call and ``--steady`` steady calls (JAX's
  compilation cache off). Reported: the median steady call of each, their ratio (and
  its min / max over the rounds' medians);
- how many values of each Dataset variable differ between the two (the power rounds
  differently, so the step sequences and, in a chaotic system, some flags move);
- ``--exact K``: at the K regular points (both runs regular) whose amplitudes moved
  most, the exact event-driven solution's amplitudes (``stickslip_jax.testing``), and
  each run's largest relative amplitude error there: whether the change makes the
  smoothed solve more or less accurate.

Usage::

    python benchmarks/controller_power.py --repeats 5 --exact 8 \\
        --json benchmarks/build/controller_power.json
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import textwrap

import _common as C
import numpy as np

OUT = C.BUILD / "controller_power"
EXPRESSION = "inv_scaled_error**coeff1"
REPLACEMENT = "jnp.exp(jnp.log(inv_scaled_error) * coeff1)"


def patch_power() -> None:
    """Replace the power in diffrax's ``PIDController.adapt_step_size`` by
    ``exp(log)`` (its own source, one expression substituted)."""
    import diffrax._step_size_controller.pid as pid

    src = textwrap.dedent(inspect.getsource(pid.PIDController.adapt_step_size))
    if src.count(EXPRESSION) != 1:
        raise RuntimeError(f"diffrax's PIDController no longer computes {EXPRESSION!r}")
    namespace: dict = {}
    exec(
        compile(src.replace(EXPRESSION, REPLACEMENT), pid.__file__, "exec"), pid.__dict__, namespace
    )
    type.__setattr__(pid.PIDController, "adapt_step_size", namespace["adapt_step_size"])


def child(args) -> None:
    import time

    if args.variant == "exp_log":
        patch_power()
    import stickslip_jax as ss

    t = time.perf_counter()
    ss.classify_grid()
    first = time.perf_counter() - t
    steady = []
    for _ in range(args.steady):
        t = time.perf_counter()
        ds = ss.classify_grid()
        steady.append(time.perf_counter() - t)
    ds.to_netcdf(OUT / f"{args.variant}.nc")
    print(json.dumps({"variant": args.variant, "first_s": first, "steady_s": steady}))


def measure(variant: str, steady: int) -> dict:
    env = dict(os.environ, STICKSLIP_JAX_COMPILATION_CACHE="off")
    cmd = [sys.executable, __file__, "--child", "--variant", variant, "--steady", str(steady)]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def differences(a, b) -> dict[str, int]:
    """Values of each Dataset variable that differ between ``a`` and ``b`` (NaN equal
    to NaN)."""
    out = {}
    for name in a.data_vars:
        x, y = a[name].values, b[name].values
        differ = x != y
        if x.dtype.kind == "f":
            differ &= ~(np.isnan(x) & np.isnan(y))
        out[name] = int(differ.sum())
    return out


def exact_errors(a, b, k: int) -> list[dict]:
    """At the ``k`` points regular in both runs whose amplitudes moved most: each run's
    largest relative amplitude error against the exact solution."""
    from stickslip_jax import testing as reference

    regular = ((a.chaotic == 0).all("oscillator") & (b.chaotic == 0).all("oscillator")).values
    with np.errstate(divide="ignore", invalid="ignore"):
        moved = np.abs(b.amplitude.values / a.amplitude.values - 1).max(-1)
    moved = np.where(regular & np.isfinite(moved), moved, -1.0)
    rows = []
    for flat in np.argsort(moved.ravel())[::-1][:k]:
        i, j = np.unravel_index(flat, moved.shape)
        v0, t01 = float(a.v0[i]), float(a.T01[j])
        ref = reference.reference_indicators(reference.Params(v0, t01, float(a["T02"])))
        rows.append(
            {
                "v0": v0,
                "T01": t01,
                "moved": float(moved[i, j]),
                "error_pow": float(np.abs(a.amplitude.values[i, j] / ref["A"] - 1).max()),
                "error_exp_log": float(np.abs(b.amplitude.values[i, j] / ref["A"] - 1).max()),
            }
        )
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--steady", type=int, default=3)
    p.add_argument(
        "--exact", type=int, default=0, help="regular points checked against the exact solution"
    )
    p.add_argument("--json", default=None)
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--variant", default="pow", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    if args.child:
        child(args)
        return 0
    import stickslip_jax  # noqa: F401  (before JAX starts, as a user's script does)

    info = C.machine_info(
        benchmark="controller_power", rounds=args.repeats, steady_calls=args.steady
    )
    C.print_info(info)
    runs: dict[str, list[dict]] = {"pow": [], "exp_log": []}
    for r in range(args.repeats):
        order = ("pow", "exp_log") if r % 2 == 0 else ("exp_log", "pow")
        for variant in order:
            rec = measure(variant, args.steady)
            runs[variant].append(rec)
            print(
                f"round {r + 1}/{args.repeats} {variant}: first {rec['first_s']:.2f} s, steady "
                + ", ".join(f"{x:.3f}" for x in rec["steady_s"]),
                flush=True,
            )
    med = {v: float(np.median([x for rec in runs[v] for x in rec["steady_s"]])) for v in runs}
    per_round = [
        float(np.median(b["steady_s"]) / np.median(a["steady_s"]))
        for a, b in zip(runs["pow"], runs["exp_log"], strict=True)
    ]
    import xarray as xr

    a, b = xr.load_dataset(OUT / "pow.nc"), xr.load_dataset(OUT / "exp_log.nc")
    diff = differences(a, b)
    rows = [
        ("median steady call, pow [s]", f"{med['pow']:.3f}"),
        ("median steady call, exp(log) [s]", f"{med['exp_log']:.3f}"),
        (
            "ratio exp(log) / pow (min / max over rounds)",
            f"{med['exp_log'] / med['pow']:.3f} ({min(per_round):.3f} / {max(per_round):.3f})",
        ),
    ] + [(f"values differing: {k}", f"{v} of {a[k].size}") for k, v in diff.items()]
    print(C.table(["quantity", "value"], rows))
    errors = exact_errors(a, b, args.exact) if args.exact else []
    if errors:
        print(
            C.table(
                ["v0", "T01", "amplitude moved", "error vs exact, pow", "error vs exact, exp(log)"],
                [
                    (
                        e["v0"],
                        e["T01"],
                        f"{e['moved']:.2e}",
                        f"{e['error_pow']:.2e}",
                        f"{e['error_exp_log']:.2e}",
                    )
                    for e in errors
                ],
            )
        )
    info["load_average_1_5_15_at_end"] = [round(x, 2) for x in os.getloadavg()]
    C.save_json(
        args.json,
        {
            "info": info,
            "runs": runs,
            "median_steady_s": med,
            "ratio_per_round": per_round,
            "differences": diff,
            "exact": errors,
        },
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
