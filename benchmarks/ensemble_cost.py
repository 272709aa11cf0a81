"""Benchmark of issue 17: the cost of the twin ensemble against ``n_twins``, relative to
the twin test alone, and one solve of all copies against one solve per twin.

1. **Cost.** ``classify_grid`` on a small grid of the section T02 = 19.62 (default 48
   points: v0 = 0.5 .. 4.0 step 0.5 x T01 = 0 .. 50 step 10) with ``("twin",)`` and with
   ``("twin", EnsembleTest(n_twins=k))`` for k = 1, 8, 32, 128; a warm-up call
   (compile + run) of each selection, then ``--reps`` rounds over all selections
   (interleaved, so that a varying machine load hits them alike); median wall and CPU
   time per selection, ratios to the twin test alone.
2. **Shared steps.** At three points (Figures 7, 11b and 9), the ``n_twins`` twins and
   the nominal in *one* solve of ``1 + n_twins`` copies (one step-size sequence, the
   RMS error norm over all copies) against ``n_twins`` vmapped solves of the pair
   (nominal, twin) as ``EnsembleTest`` does: accepted steps and steady wall time, and
   the probabilities of both.

Usage::

    python benchmarks/ensemble_cost.py              # both parts
    python benchmarks/ensemble_cost.py --quick      # smoke run (4 points, 1 rep)
    python benchmarks/ensemble_cost.py --md PATH    # also write the tables
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _common import machine_info, print_info, timed  # noqa: E402

import stickslip_jax as ss  # noqa: E402
from stickslip_jax.indicators import (  # noqa: E402
    ensemble_directions,
    ensemble_offsets,
    make_args,
    natural_frequencies,
    nominal_pass,
)
from stickslip_jax.models import TwoMassBelt  # noqa: E402
from stickslip_jax.monitors import DivergenceMonitor  # noqa: E402
from stickslip_jax.numerics import (  # noqa: E402
    AbstractMonitor,
    Numerics,
    Protocol,
    hermite_extrema,
    resolve_numerics,
    resolve_protocol,
    solve_copies,
)

TWINS = (1, 8, 32, 128)


def cost(v0, t01, reps: int, twins) -> list[str]:
    n = v0.size * t01.size
    grid = {"v0": v0, "T01": t01, "T02": 19.62}
    selections = {"twin (default)": ("twin",)}
    selections |= {f"twin + ensemble({k})": ("twin", ss.EnsembleTest(n_twins=k)) for k in twins}
    warm = {}
    for label, sel in selections.items():
        warm[label] = timed(lambda sel=sel: ss.classify_grid(**grid, indicators=sel))[1]
    wall: dict[str, list[float]] = {label: [] for label in selections}
    cpu: dict[str, list[float]] = {label: [] for label in selections}
    for _ in range(reps):
        for label, sel in selections.items():
            _, w, c = timed(lambda sel=sel: ss.classify_grid(**grid, indicators=sel))
            wall[label].append(w)
            cpu[label].append(c)
    base = statistics.median(wall["twin (default)"])
    base_cpu = statistics.median(cpu["twin (default)"])
    lines = [
        f"Cost on {n} points (T02 = 19.62, v0 = {v0[0]:g}..{v0[-1]:g} x T01 = "
        f"{t01[0]:g}..{t01[-1]:g}), float64; warm-up of every selection, then {reps} "
        "interleaved rounds; medians",
        "",
        "| indicators | warm-up [s] | median wall [s] | median CPU [s] | ms / point "
        "| wall ratio to twin | CPU ratio to twin |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for label in selections:
        w, c = statistics.median(wall[label]), statistics.median(cpu[label])
        lines.append(
            f"| {label} | {warm[label]:.1f} | {w:.2f} | {c:.2f} | {1e3 * w / n:.1f} "
            f"| {w / base:.2f} | {c / base_cpu:.2f} |"
        )
    print("\n".join(lines), flush=True)
    return lines


class _AllCopiesMonitor(AbstractMonitor):
    """``max |x_i - x~_k,i|`` over the window of every copy ``k >= 1`` against copy 0."""

    def init(self, t0, y0, args):
        q = y0["q"]
        return jnp.zeros((q.shape[0] - 1, q.shape[1] // 2), q.dtype)

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        d0 = y0["q"][:1] - y0["q"][1:]
        d1 = y1["q"][:1] - y1["q"][1:]
        lo, hi = hermite_extrema(d0[:, 0::2], d1[:, 0::2], d0[:, 1::2], d1[:, 1::2], t1 - t0)
        big = jnp.maximum(jnp.abs(lo), jnp.abs(hi))
        return jnp.where(t0 >= args.t_window, jnp.maximum(acc, big), acc)

    def adjust_state(self, acc, t0, t1, y1, args):
        return acc, y1


def _shared_row(label: str, pt: tuple[float, float, float], n_twins: int) -> str:
    system = TwoMassBelt(v0=pt[0], T01=pt[1], T02=pt[2])
    pr = resolve_protocol(Protocol(), system, np.dtype("float64"))
    nu = resolve_numerics(Numerics())
    amp = nominal_pass(system, pr, nu)["amplitude"]
    args = make_args(system, pr, nu)
    omega = natural_frequencies(system, pr.y0)
    off = ensemble_offsets(ensemble_directions(0, n_twins, 2), amp, pr.perturbation, omega)
    q = pr.y0
    opts = {"solver": nu.solver, "rtol": nu.rtol, "atol": nu.atol, "max_steps": nu.max_steps}

    def shared(off):
        copies = jnp.concatenate([q[None], q[None] + off])
        return solve_copies(copies, args, monitor=_AllCopiesMonitor(), **opts)

    def pair(o):
        return solve_copies(jnp.stack([q, q + o]), args, monitor=DivergenceMonitor(), **opts)

    fs, fp = jax.jit(shared), jax.jit(jax.vmap(pair))
    jax.block_until_ready(fs(off))
    jax.block_until_ready(fp(off))
    a, ts, _ = timed(lambda: jax.block_until_ready(fs(off)))
    b, tp, _ = timed(lambda: jax.block_until_ready(fp(off)))
    pa = np.mean(np.asarray(a.acc / amp) > 1 / 3, axis=0)
    pb = np.mean(np.asarray(b.acc / amp) > 1 / 3, axis=0)
    steps = np.asarray(b.num_accepted_steps)
    return (
        f"| {label} {pt} | {int(a.num_accepted_steps)} | {ts:.3f} | {np.round(pa, 3)} "
        f"| {steps.max()} | {steps.mean():.0f} | {tp:.3f} | {np.round(pb, 3)} "
        f"| {ts / tp:.2f} |"
    )


def shared_steps(n_twins: int) -> list[str]:
    lines = [
        f"One solve of 1 + {n_twins} copies against {n_twins} vmapped pair solves "
        "(steady wall time of one point, after a warm-up)",
        "",
        "| point | shared: steps | shared [s] | shared p | pairs: max steps | pairs: mean "
        "steps | pairs [s] | pairs p | time ratio shared / pairs |",
        "|---|---:|---:|---|---:|---:|---:|---|---:|",
    ]
    for label, pt in (
        ("Fig. 7", (1.0, 30.0, 19.62)),
        ("Fig. 11b", (1.4, 29.43, 34.0)),
        ("Fig. 9", (2.5, 30.0, 19.62)),
    ):
        lines.append(_shared_row(label, pt, n_twins))
    print("\n".join(lines), flush=True)
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="4 points, 1 rep (smoke run)")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--only", choices=("cost", "shared"), default=None)
    ap.add_argument("--md", type=Path, default=None, help="also write the tables here")
    a = ap.parse_args()
    info = machine_info()
    print_info(info)
    out = [f"{k}: {v}" for k, v in info.items()] + [""]
    if a.quick:
        v0, t01, reps, twins = np.array([1.0, 2.5]), np.array([10.0, 30.0]), 1, (1, 8)
    else:
        v0, t01, reps, twins = np.arange(1, 9) * 0.5, np.arange(0.0, 51.0, 10.0), a.reps, TWINS
    if a.only in (None, "cost"):
        out += [*cost(v0, t01, reps, twins), ""]
    if a.only in (None, "shared"):
        out += [*shared_steps(8 if a.quick else 32), ""]
    if a.md is not None:
        a.md.write_text("\n".join(out) + "\n")


if __name__ == "__main__":
    main()
