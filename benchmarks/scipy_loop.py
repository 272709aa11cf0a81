"""Benchmark 2 of issue 3: what a Python user writes today, a scipy loop over the grid.

One ``scipy.integrate.solve_ivp`` solve after another, point by point, with the same
model, tolerances (rtol = atol = 1e-8, the library's float64 defaults) and protocol as
``classify_grid`` (t = 0..120, window 60..120, nominal solve for the amplitudes and the
stick statistics, then nominal + twin solved together with the twin's positions shifted
by 0.005 A_i, divergence D_i = max|x_i - x~_i| / A_i, chaotic when D_i > 1/3).

**Formulation: event-driven (exact Filippov sticking), not the smoothed friction.**
solve_ivp cannot apply the library's per-step sticking projection, so the two natural
choices are (a) the smoothed friction law alone, or (b) switching between smooth modes
with ``solve_ivp`` events. (a) is hopeless for an explicit method: inside the band
|w| < 1e-5 the friction has slope T0/band ~ 3e6 N s/m, so a stuck mass is a stiff
linear system with eigenvalue ~ -T0/(band m) ~ -1e6 1/s and RK45 is held to steps of
~1e-6 s for every second of sticking (``--smooth-probe`` measures it). (b) is what the
scipy documentation suggests and what ``stickslip_jax.testing`` does (more carefully):
each segment with fixed modes (slip with a fixed sign of w, stick with x' = v0, or
frictionless) is integrated until a terminal event (w_i = 0 for a slipping mass,
|F_i| = T0i for a stuck one), then the modes are re-decided. Extrema of x_i and of
x_i - x~_i over the window come from non-terminal events (v_i = 0, v_i - v~_i = 0) plus
the segment ends, so they are exact to the tolerance. This is the *favourable* choice
for scipy (no band, far fewer steps), so the speed-up measured against it is a lower
bound on the speed-up against (a).

Usage::

    python benchmarks/scipy_loop.py                       # 16 random section points
    python benchmarks/scipy_loop.py --points 10 --method DOP853
    python benchmarks/scipy_loop.py --quick               # 3 points, t_end = 30
    python benchmarks/scipy_loop.py --section-json benchmarks/build/section.json
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time
from dataclasses import dataclass, field

import _common as C
import numpy as np
from scipy.integrate import solve_ivp

RTOL = ATOL = 1e-8
Y0 = np.array([0.01, 0.5, 0.01, 0.5])
FIXED = {"m1": 4.0, "m2": 3.0, "k1": 11.77, "k2": 7.85, "vstar1": 4.0, "vstar2": 3.0}
#: |w| below this (relative to max(1, v0)) counts as "at belt speed" at an event.
W_TOL = 1e-9
#: Consecutive zero-length segments tolerated before the point is declared failed.
MAX_ZERO_SEGMENTS = 50

STUCK, SLIP, FREE = 0, 1, 2


@dataclass
class P:
    v0: float
    T0: tuple[float, float]
    m: tuple[float, float] = (FIXED["m1"], FIXED["m2"])
    k1: float = FIXED["k1"]
    k2: float = FIXED["k2"]
    vstar: tuple[float, float] = (FIXED["vstar1"], FIXED["vstar2"])

    def __post_init__(self):
        self.a = tuple(0.75 * t / v for t, v in zip(self.T0, self.vstar, strict=True))
        self.b = tuple(0.25 * t / v**3 for t, v in zip(self.T0, self.vstar, strict=True))

    def forces(self, x1, x2):
        return -(self.k1 + self.k2) * x1 + self.k2 * x2, self.k2 * (x1 - x2)


@dataclass
class Modes:
    """Per copy and mass: kind (STUCK / SLIP / FREE) and, when slipping, sign of w."""

    kind: np.ndarray  # (copies, 2) int
    sign: np.ndarray  # (copies, 2) float, +1 / -1


def rhs_factory(p: P, modes: Modes):
    copies = modes.kind.shape[0]
    kind = modes.kind.copy()
    sign = modes.sign.copy()

    def rhs(t, y):
        dy = np.empty_like(y)
        for c in range(copies):
            x1, v1, x2, v2 = y[4 * c : 4 * c + 4]
            F = p.forces(x1, x2)
            for i, v in enumerate((v1, v2)):
                k = kind[c, i]
                if k == STUCK:
                    dy[4 * c + 2 * i] = p.v0
                    dy[4 * c + 2 * i + 1] = 0.0
                    continue
                fr = 0.0
                if k == SLIP:
                    w = p.v0 - v
                    fr = p.T0[i] * sign[c, i] - p.a[i] * w + p.b[i] * w**3
                dy[4 * c + 2 * i] = v
                dy[4 * c + 2 * i + 1] = (F[i] + fr) / p.m[i]
        return dy

    return rhs


def terminal_events(p: P, modes: Modes):
    """Mode-switch events of every copy and mass, and the ``(copy, mass)`` of each."""
    events, tags = [], []
    for c in range(modes.kind.shape[0]):
        for i in range(2):
            k = modes.kind[c, i]
            if k == SLIP:

                def ev(t, y, c=c, i=i):
                    return p.v0 - y[4 * c + 2 * i + 1]

                # w > 0 ends when w decreases through 0; w < 0 when it increases.
                ev.direction = -1.0 if modes.sign[c, i] > 0 else 1.0
                ev.terminal = True
                events.append(ev)
                tags.append((c, i))
            elif k == STUCK:
                for s in (1.0, -1.0):

                    def ev(t, y, c=c, i=i, s=s):
                        F = p.forces(y[4 * c], y[4 * c + 2])[i]
                        return F - s * p.T0[i]

                    ev.direction = s
                    ev.terminal = True
                    events.append(ev)
                    tags.append((c, i))
    return events, tags


def decide_modes(p: P, y: np.ndarray, modes: Modes, fired=(), first: bool = False) -> None:
    """Re-decide every mass's mode at a switching instant.

    A stuck mass whose break-away event fired (or whose force exceeds T0) slips in the
    direction the force pushes it; a slipping mass at belt speed (its event fired, or
    |w| tiny) sticks when the force can be held, with v := v0, and otherwise slips on in
    the direction of the force.
    """
    scale = W_TOL * max(1.0, abs(p.v0))
    for c in range(modes.kind.shape[0]):
        F = p.forces(y[4 * c], y[4 * c + 2])
        for i in range(2):
            if p.T0[i] == 0:
                modes.kind[c, i] = FREE
                continue
            w = p.v0 - y[4 * c + 2 * i + 1]
            held = abs(F[i]) <= p.T0[i]
            push = -1.0 if F[i] > 0 else 1.0  # sign of w once the force drives the mass
            if modes.kind[c, i] == STUCK and not first:
                if (c, i) in fired or not held:
                    modes.kind[c, i] = SLIP
                    modes.sign[c, i] = push
            elif (c, i) in fired or abs(w) <= scale:
                if held:
                    modes.kind[c, i] = STUCK
                    y[4 * c + 2 * i + 1] = p.v0
                else:
                    modes.kind[c, i] = SLIP
                    modes.sign[c, i] = push
            elif first:
                modes.kind[c, i] = SLIP
                modes.sign[c, i] = 1.0 if w > 0 else -1.0


@dataclass
class SolveResult:
    status: int = 0  # 0 ok, 4 solver error / stuck in zero-length segments
    n_steps: int = 0
    n_segments: int = 0
    xmin: np.ndarray = field(default_factory=lambda: np.full(2, np.inf))
    xmax: np.ndarray = field(default_factory=lambda: np.full(2, -np.inf))
    divergence: np.ndarray = field(default_factory=lambda: np.zeros(2))
    sticks: list = field(default_factory=lambda: [[], []])  # closed (start, end) per mass


def solve(p: P, y0: np.ndarray, *, pair: bool, t_end: float, t_window: float, method: str):
    """One event-driven solve of 1 (nominal) or 2 (nominal + twin) copies."""
    copies = 2 if pair else 1
    y = np.array(y0, dtype=float)
    modes = Modes(np.full((copies, 2), SLIP), np.ones((copies, 2)))
    decide_modes(p, y, modes, first=True)
    res = SolveResult()
    start = [0.0 if modes.kind[0, i] == STUCK else None for i in range(2)]
    t = 0.0
    zero_segments = 0

    def in_window_values(ts, ys):
        """Fold states at times ts (inside the window) into the monitors."""
        if pair:
            d = ys[[0, 2]] - ys[[4, 6]]
            res.divergence = np.maximum(res.divergence, np.abs(d).max(axis=1))
        else:
            xs = ys[[0, 2]]
            res.xmin = np.minimum(res.xmin, xs.min(axis=1))
            res.xmax = np.maximum(res.xmax, xs.max(axis=1))

    while t < t_end:
        t_stop = t_window if t < t_window else t_end
        events, tags = terminal_events(p, modes)
        n_term = len(events)
        # Non-terminal extremum events: v_i = 0 (nominal), v_i - v~_i = 0 (pair).
        for i in range(2):
            if pair:
                ext = lambda t_, y_, i=i: y_[2 * i + 1] - y_[4 + 2 * i + 1]
            else:
                ext = lambda t_, y_, i=i: y_[2 * i + 1]
            ext.terminal = False
            events.append(ext)
        sol = solve_ivp(
            rhs_factory(p, modes),
            (t, t_stop),
            y,
            method=method,
            rtol=RTOL,
            atol=ATOL,
            events=events,
        )
        if sol.status == -1:
            res.status = 4
            break
        res.n_steps += len(sol.t) - 1
        res.n_segments += 1
        t_new = float(sol.t[-1])
        y = sol.y[:, -1].copy()
        if t >= t_window:
            in_window_values(sol.t[[0, -1]], sol.y[:, [0, -1]])
            for k in range(n_term, len(events)):
                if len(sol.t_events[k]):
                    in_window_values(sol.t_events[k], sol.y_events[k].T)
        zero_segments = zero_segments + 1 if t_new == t else 0
        if zero_segments > MAX_ZERO_SEGMENTS:
            res.status = 4
            break
        t = t_new
        if sol.status == 1:  # a terminal event: re-decide the modes
            before = modes.kind[0].copy()
            fired = {tags[k] for k in range(n_term) if len(sol.t_events[k])}
            decide_modes(p, y, modes, fired)
            for i in range(2):
                if before[i] != STUCK and modes.kind[0, i] == STUCK:
                    start[i] = t
                elif before[i] == STUCK and modes.kind[0, i] != STUCK:
                    res.sticks[i].append((start[i], t))
                    start[i] = None
        if not np.all(np.isfinite(y)) or np.any(np.abs(y) > 1e6):
            res.status = 3
            break
    for i in range(2):
        if start[i] is not None:
            res.sticks[i].append((start[i], t_end))
    return res


def classify_point(
    v0,
    T01,
    T02,
    *,
    t_end=120.0,
    t_window=60.0,
    method="RK45",
    alpha=1 / 3,
    delta=0.1,
    perturbation=0.005,
) -> dict:
    """The paper's indicators for one point, as ``classify_grid`` defines them."""
    p = P(v0=float(v0), T0=(float(T01), float(T02)))
    nom = solve(p, Y0, pair=False, t_end=t_end, t_window=t_window, method=method)
    amp = 0.5 * (nom.xmax - nom.xmin)
    shift = np.zeros(4)
    shift[[0, 2]] = perturbation * amp
    shift[~np.isfinite(shift)] = 0
    twin = solve(
        p,
        np.concatenate([Y0, Y0 + shift]),
        pair=True,
        t_end=t_end,
        t_window=t_window,
        method=method,
    )
    div = np.where(amp > 0, twin.divergence / np.where(amp > 0, amp, 1), np.inf)
    longest, count, total = np.zeros(2), np.zeros(2, int), np.zeros(2)
    for i in range(2):
        for s, e in nom.sticks[i]:
            length = max(min(e, t_end) - max(s, t_window), 0.0)
            if length > 0:
                longest[i] = max(longest[i], length)
                count[i] += 1
                total[i] += length
    return {
        "status": max(nom.status, twin.status),
        "amplitude": amp,
        "divergence": div,
        "chaotic": (div > alpha).astype(int),
        "max_stick_time": longest,
        "stick_count": count,
        "stick_fraction": total / (t_end - t_window),
        "brief_stick": ((count > 0) & (p.v0 * longest > delta * amp)).astype(int),
        "n_steps": nom.n_steps + twin.n_steps,
        "n_segments": nom.n_segments + twin.n_segments,
    }


def smooth_probe(v0=2.5, T01=30.0, T02=19.62, span=5.0, band=1e-5, method="RK45"):
    """Formulation (a): the smoothed law alone over [0, span], nominal copy only."""
    p = P(v0=v0, T0=(T01, T02))

    def rhs(t, y):
        F = p.forces(y[0], y[2])
        dy = np.empty(4)
        for i in range(2):
            w = p.v0 - y[2 * i + 1]
            fr = p.T0[i] * min(max(w / band, -1.0), 1.0) - p.a[i] * w + p.b[i] * w**3
            dy[2 * i] = y[2 * i + 1]
            dy[2 * i + 1] = (F[i] + fr) / p.m[i]
        return dy

    t0 = time.perf_counter()
    sol = solve_ivp(rhs, (0.0, span), Y0, method=method, rtol=RTOL, atol=ATOL)
    wall = time.perf_counter() - t0
    return {
        "span_s": span,
        "wall_s": wall,
        "n_steps": len(sol.t) - 1,
        "nfev": int(sol.nfev),
        "status": int(sol.status),
        "extrapolated_point_s": wall / span * (120.0 + 120.0 * 2),  # nominal + 2 copies
    }


def section_points():
    v0 = np.round(np.arange(1, 41) * 0.1, 10)
    t01 = np.arange(0.0, 51.0)
    V, T = np.meshgrid(v0, t01, indexing="ij")
    return V.ravel(), T.ravel()


def jax_section_per_point(args):
    """Per-point time of classify_grid on the section: from a JSON of section.py, or
    measured here (compile, then the median of ``--jax-reps`` runs)."""
    if args.section_json:
        with open(args.section_json) as f:
            main = json.load(f)["main"]
        return (
            main["steady"]["median_wall_s"] / main["points"],
            main["steady"]["median_cpu_s"] / main["points"],
            f"from {args.section_json}",
        )
    import stickslip_jax as ss

    kw = {"t_end": 30.0, "t_transient": 15.0} if args.quick else {}
    ss.classify_grid(**kw)  # compile + warm-up
    walls, cpus = [], []
    for _ in range(args.jax_reps):
        ds, w, c = C.timed(lambda: ss.classify_grid(**kw))
        walls.append(w)
        cpus.append(c)
    n = ds.n_steps.size
    return (
        statistics.median(walls) / n,
        statistics.median(cpus) / n,
        (f"measured here, median of {args.jax_reps}"),
    )


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--points", type=int, default=16, help="random section points to time")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", default="RK45", choices=["RK45", "DOP853"])
    ap.add_argument("--quick", action="store_true", help="3 points, t_end = 30 (smoke test)")
    ap.add_argument(
        "--section-json",
        default=None,
        help="take classify_grid's per-point time from section.py's JSON",
    )
    ap.add_argument("--no-jax", action="store_true", help="do not time classify_grid")
    ap.add_argument("--jax-reps", type=int, default=3)
    ap.add_argument(
        "--compare",
        default=None,
        help="section.py --save-dataset .npz to compare the indicators with",
    )
    ap.add_argument(
        "--smooth-probe",
        type=float,
        default=2.0,
        help="span [s] of the smoothed-friction probe (0: skip)",
    )
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    n_points = 3 if args.quick else args.points
    t_end, t_window = (30.0, 15.0) if args.quick else (120.0, 60.0)

    info = C.machine_info(
        benchmark="scipy_loop",
        method=args.method,
        rtol=RTOL,
        atol=ATOL,
        dtype="float64",
        formulation="event-driven (exact sticking)",
        protocol={"t_end": t_end, "t_transient": t_window},
    )
    C.print_info(info)
    V, T = section_points()
    rng = np.random.default_rng(args.seed)
    idx = np.sort(rng.choice(V.size, size=n_points, replace=False))
    rows, recs, walls, cpus = [], [], [], []
    for k in idx:
        r, w, c = C.timed(
            lambda k=k: classify_point(
                V[k], T[k], 19.62, t_end=t_end, t_window=t_window, method=args.method
            )
        )
        walls.append(w)
        cpus.append(c)
        recs.append(
            {
                "index": int(k),
                "v0": float(V[k]),
                "T01": float(T[k]),
                "wall_s": w,
                "cpu_s": c,
                **{kk: np.asarray(vv).tolist() for kk, vv in r.items()},
            }
        )
        rows.append(
            [
                V[k],
                T[k],
                r["status"],
                r["n_steps"],
                r["n_segments"],
                f"{r['amplitude'][0]:.4f}, {r['amplitude'][1]:.4f}",
                f"{r['chaotic'][0]}{r['chaotic'][1]}",
                w,
            ]
        )
        print(f"  point v0={V[k]:.1f} T01={T[k]:.0f}: {w:.2f} s", flush=True)
    print(f"## scipy solve_ivp loop ({args.method}, event-driven), {n_points} random points")
    print(
        C.table(
            [
                "v0",
                "T01",
                "status",
                "steps (2 solves)",
                "segments",
                "A1, A2",
                "chaotic 1,2",
                "time [s]",
            ],
            rows,
        )
    )
    per_point = float(np.mean(walls))
    per_point_cpu = float(np.mean(cpus))
    out = {
        "info": info,
        "points": recs,
        "per_point_wall_s": per_point,
        "per_point_cpu_s": per_point_cpu,
        "median_point_wall_s": float(np.median(walls)),
    }
    summary = [
        ["scipy per point, mean [s] (wall / CPU)", f"{per_point:.3f} / {per_point_cpu:.3f}"],
        ["scipy per point, median [s]", float(np.median(walls))],
        ["scipy: projected section (2040 points) [s]", per_point * 2040],
    ]
    if args.smooth_probe > 0 and not args.quick:
        sp = smooth_probe(span=args.smooth_probe, method=args.method)
        out["smooth_probe"] = sp
        summary.append(
            [f"smoothed-friction probe: steps in {sp['span_s']:.0f} s of one solve", sp["n_steps"]]
        )
        summary.append(
            ["smoothed-friction probe: projected per point [s]", sp["extrapolated_point_s"]]
        )
    if not args.no_jax:
        jw, jc, src = jax_section_per_point(args)
        out["jax_per_point_wall_s"], out["jax_per_point_cpu_s"] = jw, jc
        out["speedup_wall"], out["speedup_cpu"] = per_point / jw, per_point_cpu / jc
        summary += [
            [
                f"classify_grid per point on the section [ms] ({src}) (wall / CPU)",
                f"{1e3 * jw:.2f} / {1e3 * jc:.2f}",
            ],
            [
                "speed-up per point, wall (CPU)",
                f"{per_point / jw:.0f}x ({per_point_cpu / jc:.0f}x)",
            ],
        ]
    if args.compare:
        d = np.load(args.compare)
        flat = lambda a: a.reshape(-1, *a.shape[2:])
        ch, amp, st = flat(d["chaotic"]), flat(d["amplitude"]), flat(d["status"])
        agree = [bool(np.all(ch[r["index"]] == np.asarray(r["chaotic"]))) for r in recs]
        regular = [not any(r["chaotic"]) and not any(ch[r["index"]]) for r in recs]
        rel = [
            float(np.max(np.abs(np.asarray(r["amplitude"]) / amp[r["index"]] - 1)))
            for r, reg in zip(recs, regular, strict=True)
            if reg and st[r["index"]] == 0
        ]
        out["compare"] = {
            "chaotic_flags_equal": int(sum(agree)),
            "points": len(recs),
            "regular_points": int(sum(regular)),
            "max_rel_amplitude_diff_regular": max(rel) if rel else math.nan,
        }
        summary += [
            ["chaotic flags equal to classify_grid", f"{sum(agree)}/{len(recs)}"],
            ["max rel. amplitude difference, regular points", max(rel) if rel else "n/a"],
        ]
    print()
    print(C.table(["quantity", "value"], summary))
    C.save_json(args.json, out)


if __name__ == "__main__":
    main()
