"""Convergence of the regularised solver to the exact non-smooth solution.

For regular points of the paper, compares ``classify_grid``'s amplitudes ``A_i`` and
longest stick times ``max dt_st,i`` with the independent exact event-driven reference
(``stickslip_jax.testing``), while the smoothing band shrinks (at tight tolerances) and
while the tolerances shrink (at the default band). Prints Markdown tables.

Usage: ``python benchmarks/convergence.py [--quick]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import stickslip_jax as ss
from stickslip_jax import testing as reference

POINTS = [(2.5, 30.0, 19.62), (1.5, 0.5, 19.62), (1.4, 29.43, 40.0)]


def run(points, **kwargs):
    # One call per point keeps the grid exactly the named points.
    out = []
    steps = []
    for v0, t01, t02 in points:
        ds = ss.classify_grid(
            v0=np.array([v0]), T01=np.array([t01]), T02=np.array([t02]), chunk_size=1, **kwargs
        )
        out.append(ds)
        steps.append(int(ds.n_steps.values.ravel()[0]))
    return out, int(np.mean(steps))


def table(rows, header):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    t0 = time.perf_counter()
    refs = [reference.reference_indicators(reference.Params(*p)) for p in POINTS]
    print(f"reference computed in {time.perf_counter() - t0:.1f} s")

    def errs(**kwargs):
        dss, steps = run(POINTS, **kwargs)
        amp, stick = [], []
        for ds, ref in zip(dss, refs, strict=True):
            amp.append(np.max(np.abs(ds.amplitude.values.ravel() / ref["A"] - 1)))
            stick.append(np.max(np.abs(ds.max_stick_time.values.ravel() - ref["max_stick_time"])))
        return max(amp), max(stick), steps

    bands = [1e-2, 1e-3, 1e-4] if args.quick else [1e-2, 1e-3, 1e-4, 1e-5, 1e-6]
    rows = []
    for band in bands:
        amp, stick, steps = errs(regularisation=band, rtol=1e-10, atol=1e-10)
        rows.append([f"{band:g}", f"{amp:.2e}", f"{stick:.2e}", f"{steps}"])
    print("\nShrinking the smoothing band (rtol = atol = 1e-10):\n")
    print(table(rows, ["band [m/s]", "max rel. error A_i", "max error max dt_st [s]", "steps"]))

    tols = [1e-6, 1e-8] if args.quick else [1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10]
    rows = []
    for tol in tols:
        amp, stick, steps = errs(rtol=tol, atol=tol)
        rows.append([f"{tol:g}", f"{amp:.2e}", f"{stick:.2e}", f"{steps}"])
    print("\nShrinking the tolerances (default band 1e-5 m/s):\n")
    print(table(rows, ["rtol = atol", "max rel. error A_i", "max error max dt_st [s]", "steps"]))
    print(f"\npoints: {POINTS}; steps = mean accepted steps per point (both solves)")


if __name__ == "__main__":
    main()
