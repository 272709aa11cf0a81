"""Make the README's chaos-probability map: ``docs/figures/chaos_probability_T02_19.62.png``.

The twin ensemble (``indicators=("twin", "ensemble")``, 32 twins, seed 0) on a coarse
version of the paper's section T02 = 19.62 (``v0 = 0.1 .. 3.9`` step 0.2 x
``T01 = 0 .. 50`` step 2.5, 420 points; a few minutes on 2 cores), both oscillators side
by side, uncertain verdicts circled. ``--quick``: a 6 x 6 grid. Run from anywhere::

    python scripts/probability_map.py [--quick] [--output DIR] [--dpi 80]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import jax
import matplotlib.pyplot as plt
import numpy as np

import stickslip_jax as ss
from stickslip_jax.plotting import plot_chaos_probability_map

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--output", type=Path, default=REPO / "docs" / "figures")
    ap.add_argument("--dpi", type=int, default=80)
    a = ap.parse_args()
    jax.config.update("jax_enable_x64", True)
    if a.quick:
        v0, t01 = np.round(np.arange(0.5, 3.6, 0.6), 10), np.arange(0.0, 51.0, 10.0)
    else:
        v0, t01 = np.round(np.arange(0.1, 3.95, 0.2), 10), np.arange(0.0, 50.1, 2.5)
    t = time.perf_counter()
    ds = ss.classify_grid(v0=v0, T01=t01, T02=19.62, indicators=("twin", "ensemble"))
    print(f"{ds.status.size} points in {time.perf_counter() - t:.0f} s", flush=True)
    for osc in (1, 2):
        counts = np.bincount(ds.chaos_verdict.sel(oscillator=osc).values.ravel(), minlength=3)
        print(
            f"oscillator {osc}: "
            + ", ".join(f"{m} {c}" for m, c in zip(ss.VERDICT_MEANINGS, counts, strict=True)),
            flush=True,
        )
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 4.6), layout="constrained")
    for osc, ax in zip((1, 2), axes, strict=True):
        plot_chaos_probability_map(ds, osc, ax=ax)
    a.output.mkdir(parents=True, exist_ok=True)
    path = a.output / "chaos_probability_T02_19.62.png"
    fig.savefig(path, dpi=a.dpi, pil_kwargs={"optimize": True})
    print(f"wrote {path} ({path.stat().st_size / 1000:.0f} kB)")


if __name__ == "__main__":
    main()
