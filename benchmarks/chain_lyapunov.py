"""The 3-block chain's largest Lyapunov exponent against Benettin's method on the exact
event-driven flow, over an ensemble of belt speeds (accuracy, not speed).

The chain of ``tests/test_systems.py`` (``SpringBlockChain(3,
friction=InverseVelocity(1, 1))``) is transiently chaotic at many slow belt speeds: a
trajectory falls onto a periodic orbit after hundreds or thousands of seconds, at a time
that depends on every rounding, so one trajectory's exponent over 1000-3000 s is no
reference (two accurate solutions differ by up to 3x). The mean over many speeds is.

For each of ``--speeds`` belt speeds in ``0.15 .. 0.21`` m/s: the library's
``LyapunovExponent(time=60 + duration)`` (one ``classify_grid`` call, defaults) and
Benettin's method on the exact flow (``stickslip_jax.testing.solve_exact``, separation
1e-9 renormalised every 1 s, the same 60 s transient); the means, the paired
differences' mean and standard error. Results: ``benchmarks/indicators_results.md``.

Usage::

    python benchmarks/chain_lyapunov.py --duration 200 --speeds 40
    python benchmarks/chain_lyapunov.py --duration 500 --speeds 120 --json out.json
"""

from __future__ import annotations

import argparse
from multiprocessing import get_context

import _common as C
import numpy as np

import stickslip_jax as ss
from stickslip_jax import models, testing as T

LAW = models.InverseVelocity(static=1.0, delta=1.0)


def chain(v0: float) -> models.SpringBlockChain:
    return models.with_parameters(models.SpringBlockChain(3, friction=LAW), {"v0": v0})


def exact_exponent(job: tuple[float, float]) -> float:
    """Benettin's estimate on the exact flow over ``duration`` s after 60 s [s-1]."""
    v0, duration = job
    return T.benettin_exponent(chain(v0), None, duration)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=200.0, help="[s] after 60 s")
    parser.add_argument("--speeds", type=int, default=40)
    parser.add_argument("--json", default=None)
    a = parser.parse_args()
    info = C.machine_info(duration=a.duration, speeds=a.speeds)
    C.print_info(info)
    v0 = np.round(np.linspace(0.15, 0.21, a.speeds), 6)
    with get_context("spawn").Pool(C.usable_cores()) as pool:
        exact = np.array(pool.map(exact_exponent, [(float(v), a.duration) for v in v0]))
    ds = ss.classify_grid(
        chain(0.2), v0=v0, indicators=(ss.LyapunovExponent(time=60.0 + a.duration),)
    )
    if not (ds.lyapunov_status == 0).all():
        raise SystemExit("a Lyapunov solve failed")
    lib = ds.lyapunov.values.ravel()
    diff = lib - exact
    se = diff.std(ddof=1) / np.sqrt(diff.size)
    summary = {
        "mean_library": float(lib.mean()),
        "mean_exact": float(exact.mean()),
        "ratio": float(lib.mean() / exact.mean()),
        "paired_difference": float(diff.mean()),
        "standard_error": float(se),
        "median_library": float(np.median(lib)),
        "median_exact": float(np.median(exact)),
    }
    print(
        f"{a.speeds} speeds, {a.duration:.0f} s: mean library {lib.mean():.4f}, exact "
        f"{exact.mean():.4f} s-1 (ratio {summary['ratio']:.3f}); paired difference "
        f"{diff.mean():+.4f} +- {se:.4f} (1 s.e.); medians {np.median(lib):.4f} and "
        f"{np.median(exact):.4f}"
    )
    C.save_json(
        a.json,
        {
            "info": info,
            **summary,
            "v0": v0.tolist(),
            "library": lib.tolist(),
            "exact": exact.tolist(),
        },
    )


if __name__ == "__main__":
    main()
