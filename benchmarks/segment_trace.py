"""Tracing one segment of the queue: ``jax.vmap(continue_segments)`` against
``continue_lanes`` (issue 13, twelfth step; RESULTS.md, section AB).

A segment of ``queued_solves`` (64 steps of every lane, the paper's full protocol on
the section T02 = 19.62) for ``--lanes`` lanes of both passes: the nominal solve (one
copy, the window monitor) and the twin solve (two copies, the divergence monitor). Each
form is traced (``jax.jit(f).trace``) and lowered to StableHLO from a fresh function
each time, the two forms alternated in one process, ``--rounds`` times; the first round
is left out (imports and caches). What is timed is JAX's Python work before XLA, the
part of a first call that the two forms can change: XLA compiles the same program from
both (RESULTS.md, section AB).

Usage::

    python benchmarks/segment_trace.py --rounds 6 --json benchmarks/build/segment_trace.json
"""

from __future__ import annotations

import argparse
import statistics
import time

import _common as C


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--lanes", type=int, default=128)
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--json", default=None)
    a = p.parse_args()

    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    from stickslip_jax import models
    from stickslip_jax.indicators import make_args, nominal_monitor
    from stickslip_jax.monitors import DivergenceMonitor
    from stickslip_jax.numerics import continue_lanes, continue_segments, fresh_segments

    template, protocol, numerics = C.sweep_context(models.TwoMassBelt(T02=19.62))
    rng = np.random.default_rng(0)
    v0 = jnp.asarray(rng.uniform(0.1, 4.0, a.lanes))
    t01 = jnp.asarray(rng.uniform(0.0, 50.0, a.lanes))

    def point_args(v, t):
        point = models.with_parameters(template, {"v0": v, "T01": t})
        return make_args(point, protocol, numerics)

    args = jax.vmap(point_args)(v0, t01)
    y0 = jnp.broadcast_to(protocol.y0[None], (a.lanes, 1, protocol.y0.shape[-1]))
    passes = {
        "nominal": (y0, nominal_monitor(numerics)),
        "twin": (jnp.concatenate([y0, y0.at[..., 0].add(1e-3)], axis=1), DivergenceMonitor()),
    }
    info = C.machine_info(lanes=a.lanes, rounds=a.rounds, steps_per_segment=64)
    C.print_info(info)
    rows, out = [], {}
    for name, (q0, monitor) in passes.items():
        kw = {"solver": numerics.solver, "monitor": monitor}
        kw |= {"rtol": numerics.rtol, "atol": numerics.atol}
        states = jax.vmap(lambda q, ar, kw=kw: fresh_segments(q, ar, **kw))(q0, args)
        kw = kw | {"steps": 64, "max_steps": numerics.max_steps}

        def forms(kw=kw):
            # Fresh functions every round: JAX caches the trace of a function it has seen.
            return {
                "vmap(continue_segments)": lambda s, ar: jax.vmap(
                    lambda s1, a1: continue_segments(s1, a1, **kw)
                )(s, ar),
                "continue_lanes": lambda s, ar: continue_lanes(s, ar, **kw),
            }

        times = {f: {"trace": [], "lower": []} for f in forms()}
        for _ in range(a.rounds):
            for f, fn in forms().items():
                t0 = time.perf_counter()
                traced = jax.jit(fn).trace(states, args)
                t1 = time.perf_counter()
                traced.lower()
                t2 = time.perf_counter()
                times[f]["trace"].append(t1 - t0)
                times[f]["lower"].append(t2 - t1)
        for f, t in times.items():
            tr, lo = t["trace"][1:], t["lower"][1:]
            rows.append([name, f, statistics.median(tr), min(tr), max(tr), statistics.median(lo)])
        out[name] = times
    print(C.table(["pass", "form", "trace median [s]", "min", "max", "lowering median [s]"], rows))
    C.save_json(a.json, {"info": info, "times": out})


if __name__ == "__main__":
    main()
