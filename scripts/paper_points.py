"""The paper's named points (Figures 7-13): the paper's statements beside the exact
event-driven reference (``stickslip_jax.testing``) and ``classify_grid`` at its defaults.

Prints the Markdown table of the README's "The paper and the exact solution" section::

    python scripts/paper_points.py
"""

from __future__ import annotations

import stickslip_jax as ss
from stickslip_jax import testing as reference

CLASS = {0: "none", 1: "<0.5", 2: "0.5-2", 3: "2-5", 4: ">5"}

#: figure, (v0, T01, T02), what the paper says: chaotic (1/0/None) and stick class per
#: oscillator (None where the paper says nothing).
POINTS = (
    ("7", (1.0, 30.0, 19.62), (1, 1), (3, 4)),
    ("8", (0.9, 29.43, 15.0), (1, 1), (3, 4)),
    ("9", (2.5, 30.0, 19.62), (0, 0), (2, 1)),
    ("10", (1.5, 0.5, 19.62), (0, 0), (0, 3)),
    ("11a", (1.4, 29.43, 40.0), (0, 0), (None, None)),
    ("11b", (1.4, 29.43, 34.0), (1, 1), (None, None)),
    ("12", (3.4, 41.0, 19.62), (None, 1), (None, 0)),
    ("13", (3.3, 29.43, 36.0), (None, 1), (None, 0)),
)


def _flag(c):
    return "-" if c is None else ("chaotic" if c else "regular")


def _cls(c):
    return "-" if c is None else CLASS[c]


def main() -> None:
    print(
        "| Fig. | (v0, T01, T02) | paper: osc. 1 / osc. 2 | exact D1, D2 | exact: osc. 1 / osc. 2 "
        "| ours D1, D2 | ours: osc. 1 / osc. 2 |"
    )
    print("|---|---|---|---|---|---|---|")
    for fig, point, chaotic, classes in POINTS:
        ref = reference.reference_indicators(reference.Params(*point))
        v0, t01, t02 = point
        ds = ss.classify_grid(v0=v0, T01=t01, T02=t02)

        def both(chaos, cls):
            return " / ".join(f"{_flag(chaos[i])}, {_cls(cls[i])}" for i in range(2))

        ours_ch = [int(ds.chaotic.sel(oscillator=i).item()) for i in (1, 2)]
        ours_cl = [int(ds.stick_class.sel(oscillator=i).item()) for i in (1, 2)]
        ours_d = ds.divergence.values.ravel()
        print(
            f"| {fig} | {point} | {both(chaotic, classes)} "
            f"| {ref['D'][0]:.3f}, {ref['D'][1]:.3f} "
            f"| {both([int(c) for c in ref['chaotic']], [int(c) for c in ref['stick_class']])} "
            f"| {ours_d[0]:.3f}, {ours_d[1]:.3f} | {both(ours_ch, ours_cl)} |"
        )
    print("\nD_i = max |x_i - x~_i| / A_i over t = 60..120 s; chaotic when D_i > 1/3.")
    print(f"stickslip_jax {ss.__version__}; reference: DOP853 rtol 1e-11, event location.")


if __name__ == "__main__":
    main()
