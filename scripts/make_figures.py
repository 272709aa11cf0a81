"""Make the README's figures: small PNGs in ``docs/figures/``.

- ``classification_T02_19.62.png``: chaos domains and stick classes of both oscillators over
  ``v0 x T01`` at ``T02 = 19.62`` (the paper's Figures 3 and 5);
- ``classification_T01_29.43.png``: the same over ``v0 x T02`` at ``T01 = 29.43``
  (Figures 4 and 6);
- ``phase_portrait_fig7.png``, ``phase_portrait_fig9.png``: phase portraits at the paper's
  chaotic point of Figure 7 (``v0 = 1, T01 = 30, T02 = 19.62``) and regular point of Figure 9
  (``v0 = 2.5``, same ``T01``, ``T02``);
- ``orbit_diagram_T01_30.png``: the orbit diagram (local maxima of ``x_1``, ``x_2`` in the
  window) over ``v0 = 0.1 .. 4.0`` step 0.01 at ``T01 = 30``, ``T02 = 19.62`` (the line
  through Figures 7 and 9), chaotic points by the twin test in orange (``--quick``: step 0.1).

By default the sections use the paper's grid (``ss.paper_axis``: ``v0 = 0.1 .. 4.0`` step 0.1
x ``T0 = 0 .. 50`` step 1, 2040 points each; a minute or a few per section on a laptop CPU);
``--quick`` uses a coarse grid (``v0`` step 0.5, ``T0`` step 10) for a fast check. Each
figure's title says which grid it shows. Run from anywhere::

    python scripts/make_figures.py [--quick] [--output DIR] [--dpi 80] [--only orbit]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

import stickslip_jax as ss
from stickslip_jax.plotting import plot_classification, plot_orbit_diagram, plot_phase_portrait

REPO = Path(__file__).resolve().parents[1]
DEFAULT_OUTPUT = REPO / "docs" / "figures"
MAX_BYTES = 200_000

#: (file stem, paper figure, (v0, T01, T02)) of the phase portraits.
PORTRAITS = (
    ("phase_portrait_fig7", "Figure 7", (1.0, 30.0, 19.62)),
    ("phase_portrait_fig9", "Figure 9", (2.5, 30.0, 19.62)),
)
CLASS_LABEL = ("slip-slip", "max stick < 0.5 s", "0.5-2 s", "2-5 s", "> 5 s")


def axes_for(quick: bool) -> tuple[np.ndarray, np.ndarray]:
    """The ``v0`` axis and the swept ``T0`` axis."""
    if quick:
        return np.round(np.arange(0.5, 4.01, 0.5), 10), np.arange(0.0, 51.0, 10.0)
    return ss.paper_axis("v0"), ss.paper_axis("T01")


def grid_text(v0: np.ndarray, t0: np.ndarray, swept: str, quick: bool) -> str:
    kind = "coarse quick grid" if quick else "the paper's grid"
    return (
        f"{kind}: v0 = {v0[0]:g}..{v0[-1]:g} step {v0[1] - v0[0]:g} m/s x "
        f"{swept} = {t0[0]:g}..{t0[-1]:g} step {t0[1] - t0[0]:g} N ({v0.size * t0.size} points)"
    )


def save(fig, path: Path, dpi: int) -> Path:
    fig.savefig(path, dpi=dpi, pil_kwargs={"optimize": True})
    plt.close(fig)
    size = path.stat().st_size
    print(f"wrote {path} ({size / 1000:.0f} kB)", flush=True)
    if size > MAX_BYTES:
        print(f"  warning: larger than {MAX_BYTES / 1000:.0f} kB; lower --dpi", flush=True)
    return path


def orbit_figure(args) -> Path:
    """The orbit diagram over ``v0`` at ``T01 = 30``, ``T02 = 19.62``, both oscillators."""
    step = 0.1 if args.quick else 0.01
    line_v0 = np.round(np.arange(0.1, 4.0001, step), 10)
    start = time.perf_counter()
    ds = ss.classify_grid(
        v0=line_v0, T01=30.0, T02=19.62, indicators=("twin", "maxima"), progress=True
    )
    print(f"orbit line: {line_v0.size} points in {time.perf_counter() - start:.0f} s")
    fig, axes = plt.subplots(2, 1, figsize=(8.0, 6.4), sharex=True)
    for osc, ax in zip((1, 2), axes, strict=True):
        plot_orbit_diagram(ds, "v0", osc, ax=ax, markersize=1.2, title="")
        ax.set_title(f"oscillator {osc}", fontsize="medium")
    axes[0].set_xlabel("")
    fig.suptitle(
        "Orbit diagram at T01 = 30, T02 = 19.62 N (through the paper's Figures 7, 9):\n"
        f"maxima of x_i in t = 60..120 s, v0 step {step:g} m/s ({line_v0.size} points); "
        "orange: chaotic (twin test)",
        fontsize="medium",
    )
    fig.tight_layout()
    return save(fig, args.output / "orbit_diagram_T01_30.png", args.dpi)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="coarse grid (v0 step 0.5, T0 step 10)"
    )
    parser.add_argument("--output", type=Path, default=DEFAULT_OUTPUT, help="output directory")
    parser.add_argument("--dpi", type=int, default=80, help="resolution of the PNGs")
    parser.add_argument(
        "--only",
        choices=("sections", "portraits", "orbit"),
        action="append",
        help="make only these figures (repeatable; default all)",
    )
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    only = set(args.only or ("sections", "portraits", "orbit"))

    v0, t0 = axes_for(args.quick)
    written = []
    sections = (
        ("T02", ss.PAPER_SECTION_T02, "T01", "3 and 5"),
        ("T01", ss.PAPER_SECTION_T01, "T02", "4 and 6"),
    )
    if "sections" not in only:
        sections = ()
    for fixed, value, swept, figures in sections:
        start = time.perf_counter()
        ds = ss.classify_grid(v0=v0, **{swept: t0, fixed: value}, progress=True)
        elapsed = time.perf_counter() - start
        n_bad = int((ds.status != 0).sum())
        print(
            f"section {fixed} = {value}: {ds.status.size} points in {elapsed:.0f} s, {n_bad} not ok"
        )
        res = plot_classification(ds, x="v0", y=swept)
        res.fig.suptitle(
            f"Section {fixed} = {value:g} N (the paper's Figures {figures}): chaos domains (top) "
            f"and stick classes (bottom)\n{grid_text(v0, t0, swept, args.quick)}",
            fontsize="medium",
        )
        written.append(
            save(res.fig, args.output / f"classification_{fixed}_{value:g}.png", args.dpi)
        )

    for stem, figure, (pv0, t01, t02) in PORTRAITS if "portraits" in only else ():
        point = ss.classify_grid(v0=pv0, T01=t01, T02=t02)
        ours = "; ".join(
            f"osc. {osc}: {'chaotic' if int(point.chaotic.sel(oscillator=osc)) else 'regular'}, "
            f"{CLASS_LABEL[int(point.stick_class.sel(oscillator=osc))]}"
            for osc in (1, 2)
        )
        traj = ss.simulate(v0=pv0, T01=t01, T02=t02)
        res = plot_phase_portrait(traj)
        res.fig.suptitle(
            f"The paper's {figure} point, t = 60..120 s; classify_grid: {ours}", fontsize="medium"
        )
        written.append(save(res.fig, args.output / f"{stem}.png", args.dpi))

    if "orbit" in only:
        written.append(orbit_figure(args))

    print(f"{len(written)} figures in {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
