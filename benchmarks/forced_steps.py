"""What the step cap and the hidden-stick check cost, and what they correct.

A stuck mass's steps grow long (its motion has no error to control). Two checks keep
them honest (CHANGELOG, RESULTS.md section AM):

- the *step cap*: a step is at most ``system.time_scale() / 8`` (a forcing's period;
  ``numerics.max_step``), so a forcing cannot pass the static limit and come back
  inside one step of a stuck mass;
- the *hidden-stick check*: a step over which a slipping mass's velocity reaches the
  belt's and comes back is rejected (laws with a static excess only, Coulomb's).

Each system's grid (``classify_grid``, the full protocol over 40 s, ``--side`` squared
points, default 1024) is
timed in fresh processes, with the checks (the library as it is) and without them (the
cap and the check switched off in the child before its first call), alternated
``--rounds`` times; the median steady call of each. On a line of 16 forcing
frequencies the amplitudes of both are compared with the exact event-driven reference
(``stickslip_jax.testing.reference_indicators``, itself converged: its DOP853 steps at
most a 32nd of the period).

Usage::

    python benchmarks/forced_steps.py --json benchmarks/build/forced_steps.json
    python benchmarks/forced_steps.py --part cost --side 64 --rounds 6
    python benchmarks/forced_steps.py --quick      # one round, 4 frequencies
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import _common as C
import numpy as np

import stickslip_jax  # noqa: F401  (before JAX starts)

CHILD = """
import json, os, sys, time
import numpy as np
import stickslip_jax as ss
from stickslip_jax import models
if os.environ["VARIANT"] == "off":
    import stickslip_jax.numerics._controller as controller
    import stickslip_jax.numerics._solver as solver
    controller.max_step = lambda system, dtype: None
    solver.has_static_excess = lambda system: False
law = models.Coulomb(static=1.0, kinetic=0.5)
case = os.environ["CASE"]
protocol = dict(t_end=40.0, t_transient=20.0, y0=(0.0, 0.1))
if case == "coulomb":
    system = models.SingleMassBelt(v0=0.1, friction=law)
    side = int(os.environ["SIDE"])
    grid = dict(v0=np.linspace(0.05, 0.5, side), k=np.linspace(0.5, 2.0, side))
elif case == "forced":
    system = models.SingleMassBelt(v0=0.1, friction=law, forces=models.HarmonicForcing(F=0.4))
    side = int(os.environ["SIDE"])
    grid = dict(v0=np.linspace(0.05, 0.5, side), Omega=np.linspace(0.5, 30.0, side))
else:  # the line compared with the exact reference
    system = models.SingleMassBelt(v0=0.1, friction=law, forces=models.HarmonicForcing(F=0.4))
    grid = dict(Omega=json.loads(os.environ["OMEGAS"]))
ds = ss.classify_grid(system, **grid, **protocol)
steady = []
for _ in range(int(os.environ["STEADY"])):
    t = time.perf_counter()
    ds = ss.classify_grid(system, **grid, **protocol)
    steady.append(time.perf_counter() - t)
print(json.dumps({"steady_s": steady, "amplitude": ds.amplitude.values.ravel().tolist(),
                  "n_steps": float(ds.n_steps.values.mean())}))
"""


def _child(variant: str, case: str, steady: int, omegas=(), side: int = 32) -> dict:
    env = dict(os.environ, VARIANT=variant, CASE=case, STEADY=str(steady), SIDE=str(side))
    env["OMEGAS"] = json.dumps(list(omegas))
    out = subprocess.run(
        [sys.executable, "-c", CHILD], env=env, cwd=C.REPO, capture_output=True, text=True
    )
    if out.returncode:
        raise RuntimeError(f"child {variant}/{case} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def part_cost(rounds: int, out: dict, side: int = 32) -> None:
    rows = []
    for case in ("coulomb", "forced"):
        times = {"on": [], "off": []}
        steps = {}
        for r in range(rounds):
            for variant in ("on", "off") if r % 2 == 0 else ("off", "on"):
                res = _child(variant, case, steady=5, side=side)
                times[variant] += res["steady_s"]
                steps[variant] = res["n_steps"]
        on, off = np.median(times["on"]), np.median(times["off"])
        rows.append([case, off, on, on / off, steps["off"], steps["on"]])
        out[case] = {"times_s": times, "mean_steps": steps}
    print(f"## steady call of a {side * side}-point grid, without and with the checks")
    headers = ["grid", "without [s]", "with [s]", "ratio", "steps without", "steps with"]
    print(C.table(headers, rows))


def part_accuracy(n: int, out: dict) -> None:
    from stickslip_jax import models, testing

    omegas = np.linspace(0.5, 30.0, n).tolist()
    law = models.Coulomb(static=1.0, kinetic=0.5)
    exact = []
    for omega in omegas:
        system = models.SingleMassBelt(
            v0=0.1, friction=law, forces=models.HarmonicForcing(F=0.4, Omega=omega)
        )
        ref = testing.reference_indicators(system, y0=(0.0, 0.1), t_end=40.0, t_transient=20.0)
        exact.append(float(ref["A"][0]))
    exact = np.asarray(exact)
    rows = []
    for variant in ("off", "on"):
        amp = np.asarray(_child(variant, "line", steady=0, omegas=omegas)["amplitude"])
        err = np.abs(amp - exact) / exact
        rows.append([variant, int(np.sum(err > 1e-4)), float(np.max(err))])
        out[f"line_{variant}"] = {"amplitude": amp.tolist(), "relative_error": err.tolist()}
    out["line_exact"] = {"omega": omegas, "amplitude": exact.tolist()}
    print(f"## amplitude against the exact reference, {n} frequencies 0.5..30 rad/s")
    print(C.table(["checks", "points off by > 1e-4", "largest relative error"], rows))


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--frequencies", type=int, default=16)
    parser.add_argument("--side", type=int, default=32, help="grid points per axis")
    parser.add_argument("--part", action="append", choices=["accuracy", "cost"])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    if args.quick:
        args.rounds, args.frequencies = 1, 4
    parts = args.part or ["accuracy", "cost"]
    info = C.machine_info(rounds=args.rounds, frequencies=args.frequencies, side=args.side)
    C.print_info(info)
    out: dict = {"info": info}
    if "accuracy" in parts:
        part_accuracy(args.frequencies, out)
    if "cost" in parts:
        part_cost(args.rounds, out, args.side)
    out["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    print(f"load average at the end: {out['load_average_end']}")
    C.save_json(args.json, out)


if __name__ == "__main__":
    main()
