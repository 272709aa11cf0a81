"""Cost of the derivative of ``stickslip_jax.amplitudes`` against its forward cost.

Issue 4. One parameter set per call (the paper's Figure 9 point by default), float64,
the defaults of ``amplitudes`` (Kvaerno5 + Newton, rtol = atol = 1e-10, smoothing
1e-5 m/s, dt_sample 0.01 s, t = 0..120 s, window 60..120 s). For each variant: the
first call (compilation + one run) and the median of steady runs (wall and process CPU
time), and the ratio to the forward solve:

- ``forward``: ``jit(amplitudes)``;
- ``grad A_1 (reverse)``: ``jit(grad(A_1))`` w.r.t. v0, ``RecursiveCheckpointAdjoint``;
- ``jacrev 3`` / ``jacrev 9``: the (2, 3) / (2, 9) Jacobian, reverse mode;
- ``jacfwd 1`` / ``jacfwd 3`` / ``jacfwd 9``: forward mode (``ForwardMode``);
- ``vmap(jacfwd 1)`` over ``--batch`` points (per point).

``--accuracy`` also prints the validation tables (a few minutes): the central finite
differences of the exact event-driven reference (``stickslip_jax.testing``) for several
steps h at the regular points of Figures 9, 10 and 11a (the plateau), the relative
error of ``jacfwd`` at the defaults against the plateau value, and the convergence of
the largest error in ``smoothing`` and ``rtol``.

Usage::

    python benchmarks/gradients.py [--reps 3] [--batch 4] [--accuracy] [--skip-cost]
        [--quick] [--json PATH]
"""

from __future__ import annotations

import argparse
import dataclasses
import subprocess

import jax
import jax.numpy as jnp
import numpy as np

jax.config.update("jax_enable_x64", True)

from _common import REPO, machine_info, print_info, repeat, save_json, table, timed  # noqa: E402

import stickslip_jax as ss  # noqa: E402
from stickslip_jax import testing as R  # noqa: E402

NAMES = ss.PARAMETER_NAMES
POINTS = {
    "fig9": (2.5, 30.0, 19.62),
    "fig10": (1.5, 0.5, 19.62),
    "fig11a": (1.4, 29.43, 40.0),
}


def short_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def amps9(p, **options):
    kw = dict(zip(NAMES[3:], p[3:], strict=True))
    return ss.amplitudes(p[0], p[1], p[2], **kw, **options)


def params9(point) -> jnp.ndarray:
    values = {**ss.DEFAULT_PARAMETERS, **dict(zip(NAMES[:3], point, strict=True))}
    return jnp.asarray([float(values[n]) for n in NAMES])


def variants():
    def sub(k, adjoint):
        def f(q, p):
            return amps9(p.at[:k].set(q), adjoint=adjoint)

        return f

    fwd3, rev3 = sub(3, "forward"), sub(3, "reverse")
    fwd1, fwd9 = sub(1, "forward"), sub(9, "forward")
    rev9 = sub(9, "reverse")
    return {
        "forward": jax.jit(lambda p: amps9(p)),
        "grad A_1 (reverse, v0)": jax.jit(
            lambda p: jax.grad(lambda v: amps9(p.at[0].set(v))[0])(p[0])
        ),
        "jacrev 3 (v0, T01, T02)": jax.jit(lambda p: jax.jacrev(rev3)(p[:3], p)),
        "jacrev 9 (all)": jax.jit(lambda p: jax.jacrev(rev9)(p, p)),
        "jacfwd 1 (v0)": jax.jit(lambda p: jax.jacfwd(fwd1)(p[:1], p)),
        "jacfwd 3 (v0, T01, T02)": jax.jit(lambda p: jax.jacfwd(fwd3)(p[:3], p)),
        "jacfwd 9 (all)": jax.jit(lambda p: jax.jacfwd(fwd9)(p, p)),
    }


def block(x):
    return jax.tree_util.tree_map(lambda a: np.asarray(a), x)


def cost_table(point, reps: int, batch: int, only: list[str] | None):
    p = params9(point)
    rows, payload = [], {}
    base = None
    for name, fn in variants().items():
        if only and name not in only:
            continue
        _, first, _ = timed(lambda fn=fn: block(fn(p)))
        _, t = repeat(lambda fn=fn: block(fn(p + 1e-3)), reps)
        if name == "forward":
            base = t.median
        rows.append([name, first, t.median, t.median_cpu, t.median / base])
        payload[name] = {"first_call_s": first, **t.as_dict()}
        print(f"  {name}: first {first:.1f} s, steady {t.median:.2f} s", flush=True)
    if batch > 0:
        rng = np.random.default_rng(0)
        v0s = point[0] + 0.05 * rng.standard_normal(batch)
        P = jnp.stack([params9((v, point[1], point[2])) for v in v0s])
        fn = jax.jit(
            jax.vmap(jax.jacfwd(lambda v, p: amps9(p.at[0].set(v), adjoint="forward"), argnums=0))
        )
        _, first, _ = timed(lambda: block(fn(P[:, 0], P)))
        _, t = repeat(lambda: block(fn(P[:, 0] + 1e-3, P)), reps)
        name = f"vmap(jacfwd 1) x {batch}, per point"
        rows.append([name, first, t.median / batch, t.median_cpu / batch, t.median / batch / base])
        payload[name] = {"first_call_s": first, "batch": batch, **t.as_dict()}
    return rows, payload


# --------------------------------------------------------------------------------------
# Accuracy (the exact reference)
# --------------------------------------------------------------------------------------


def exact_amplitude(params):
    sol = R.solve_exact(params, R.DEFAULT_Y0, 120.0)
    return np.array([0.5 * (e[1] - e[0]) for e in (sol.extrema(i, 60.0, 120.0) for i in range(2))])


def exact_fd(params, name, h):
    v = getattr(params, name)
    plus = exact_amplitude(dataclasses.replace(params, **{name: v + h}))
    minus = exact_amplitude(dataclasses.replace(params, **{name: v - h}))
    return (plus - minus) / (2 * h)


def accuracy(quick: bool):
    hs = (1e-3, 1e-4, 1e-5) if quick else (1e-2, 1e-3, 1e-4, 1e-5, 1e-6)
    study_rows, plateau = [], {}
    for name, point in POINTS.items():
        params = R.Params(*point)
        for p in ("v0", "T01", "T02"):
            fds = np.array([exact_fd(params, p, h) for h in hs])
            plateau[(name, p)] = fds[list(hs).index(1e-4)]
            for i in range(2):
                study_rows.append([name, f"dA_{i + 1}/d{p}", *[f"{f[i]:.7f}" for f in fds]])
        print(f"  step study {name} done", flush=True)
    print("\n## finite differences of the exact reference, central, step h\n")
    print(table(["point", "derivative", *[f"h={h:g}" for h in hs]], study_rows))

    exact_a = {name: exact_amplitude(R.Params(*pt)) for name, pt in POINTS.items()}

    def jac_at(smoothing, rtol):
        def f(q):
            a = ss.amplitudes(
                q[0], q[1], q[2], adjoint="forward", smoothing=smoothing, rtol=rtol, atol=rtol
            )
            return a, a

        g = jax.jit(jax.jacfwd(f, has_aux=True))
        out = {name: g(jnp.asarray(pt)) for name, pt in POINTS.items()}
        return {k: np.asarray(v[0]) for k, v in out.items()}, {
            k: np.asarray(v[1]) for k, v in out.items()
        }

    default, default_a = jac_at(1e-5, 1e-10)
    rows = []
    for name in POINTS:
        for j, p in enumerate(("v0", "T01", "T02")):
            fd = plateau[(name, p)]
            for i in range(2):
                g = float(default[name][i, j])
                err = f"{abs(g / fd[i] - 1):.1e}"
                rows.append([name, f"dA_{i + 1}/d{p}", f"{g:.6f}", f"{fd[i]:.6f}", err])
    print("\n## jacfwd at the defaults vs FD of the exact reference (h = 1e-4)\n")
    print(table(["point", "derivative", "amplitudes", "exact FD", "rel. error"], rows))

    conv_rows = []
    settings = [(1e-5, 1e-10), (1e-5, 1e-8)] if quick else [
        (1e-3, 1e-10), (1e-4, 1e-10), (1e-5, 1e-10), (1e-6, 1e-10), (1e-5, 1e-8), (1e-5, 1e-9)
    ]  # fmt: skip
    for eps, rtol in settings:
        if (eps, rtol) == (1e-5, 1e-10):
            jac, amp = default, default_a
        else:
            jac, amp = jac_at(eps, rtol)
        worst = max(
            abs(jac[n][i, j] / plateau[(n, p)][i] - 1)
            for n in POINTS
            for j, p in enumerate(("v0", "T01", "T02"))
            for i in range(2)
        )
        worst_a = max(float(np.max(np.abs(amp[n] / exact_a[n] - 1))) for n in POINTS)
        conv_rows.append([eps, rtol, f"{worst_a:.1e}", f"{worst:.1e}"])
        print(f"  smoothing {eps:g}, rtol {rtol:g}: worst {worst:.2e}", flush=True)
    print("\n## convergence: largest relative errors (6 amplitudes, 18 derivatives)\n")
    print(table(["smoothing [m/s]", "rtol = atol", "A_i", "dA_i/dp"], conv_rows))
    return {"step_study": study_rows, "gradient_vs_fd": rows, "convergence": conv_rows}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--point", default="fig9", choices=sorted(POINTS))
    ap.add_argument("--accuracy", action="store_true")
    ap.add_argument("--skip-cost", action="store_true", help="only the accuracy tables")
    ap.add_argument("--quick", action="store_true", help="smoke run, not a benchmark")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    info = machine_info(
        commit_short=short_commit(), point=args.point, dtype="float64", defaults="see docstring"
    )
    print_info(info)
    only = ["forward", "grad A_1 (reverse, v0)", "jacfwd 1 (v0)"] if args.quick else None
    reps = 1 if args.quick else args.reps
    batch = 0 if args.quick else args.batch
    payload = {}
    if not args.skip_cost:
        rows, payload = cost_table(POINTS[args.point], reps, batch, only)
        print(f"\n## cost per point at {args.point} {POINTS[args.point]}\n")
        print(
            table(
                ["variant", "first call [s]", "steady wall [s]", "steady CPU [s]", "x forward"],
                rows,
            )
        )
    out = {"machine": info, "cost": payload}
    if args.accuracy:
        out["accuracy"] = accuracy(args.quick)
    save_json(args.json, out)


if __name__ == "__main__":
    main()
