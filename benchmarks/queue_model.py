"""Issue 13: a model of the queue of solves, to see where its idle lane-steps are.

``numerics.queued_solves`` runs ``lanes`` solves side by side in segments of ``steps``
steps; after each segment a lane whose solve is done takes the next solve of its
device's queue. A lane-step is computed for every lane of every segment until the
segment's slowest lane is done, so a lane idles (a) from its solve's end to its
segment's end, and (b) at the end of the queue, when there is no solve left for it.
This script replays that schedule in NumPy from the steps each solve tries, without
JAX: the points dealt to the devices in turn (device ``d`` of ``D`` takes points
``d, d + D, ...``), the first pass in grid order, the second sorted by the first's
accepted steps plus three times its rejected steps, most first (as
``sweep._batch._queued_group`` does with ``sweep.CLASSIFY_QUEUED``'s ``twin_cost``;
``--twin-order tried``: by the steps it tried, as in section AF; ``accepted``: by its
accepted steps, as before section AF). The steps tried per point come from the C reference
(``c_reference/stickslip.c``: ``attempts_nominal`` and ``attempts_twin``), run once on
the paper's section, or from ``--from`` (a C output file). The C reference is an
independent implementation of the library's solver; its accepted steps differ from the
library's by 0.37 % at the median point of the section (at most 10 %), so the replay is
a model of the library's queue, not the queue itself.

Reported for each layout (lanes x steps per segment): the lane utilisation of both
passes (steps tried / lane-steps computed, as the queue's own ``QueueStats``), what
is lost to segment ends (against the same layout with one step per segment) and to
the queue's tail, the spread of the devices' lane-steps, and the cost of all
lane-steps against the default layout's, weighting a twin lane-step as two (its two
copies). ``--shrink 64,32`` also models a queue that narrows to those lane counts
once it is empty and no more lanes are busy than that (not in the library: it would
need a compiled step loop per width).

Usage::

    python benchmarks/queue_model.py --json benchmarks/build/queue_model.json
    python benchmarks/queue_model.py --from benchmarks/build/q_c_lanes.txt \\
        --layouts 128:64,64:64 --shrink 64
"""

from __future__ import annotations

import argparse

import _common as C
import c_compare
import numpy as np

#: The library's defaults: lanes (``sweep.CPU_CHUNK_POINTS``) and steps per segment
#: (``sweep._passes.SEGMENT_STEPS``).
DEFAULT = (128, 64)


def queue(costs: np.ndarray, lanes: int, steps: int, shrink=()) -> tuple[int, int]:
    """``(lane_steps, used_steps)`` of one device's queue of solves trying ``costs``
    steps each, in that order: lanes x the steps of each segment's slowest lane, and
    the steps the solves tried. ``shrink``: narrower widths the queue may run at once
    it is empty."""
    remaining = np.full(lanes, -1)  # steps left in each lane's solve; -1: free
    following = lane_steps = used = 0
    while True:
        free = np.flatnonzero(remaining < 0)[: len(costs) - following]
        remaining[free] = costs[following : following + len(free)]
        following += len(free)
        busy = remaining >= 0
        if not busy.any():
            return lane_steps, used
        taken = np.minimum(remaining[busy], steps)
        width = lanes
        if following == len(costs):
            for w in sorted(shrink, reverse=True):
                if busy.sum() <= w:
                    width = w
        lane_steps += width * int(taken.max())
        used += int(taken.sum())
        left = remaining[busy] - taken
        left[left == 0] = -1
        remaining[busy] = left


#: The first pass's cost that orders the second: the accepted steps plus three times the
#: rejected ones (the library's ``twin_cost``, section AG), the steps tried (section AF)
#: or the accepted steps (before section AF).
TWIN_ORDER = {
    "cost": lambda d: d["n_nominal"] + 3 * (d["attempts_nominal"] - d["n_nominal"]),
    "tried": lambda d: d["attempts_nominal"],
    "accepted": lambda d: d["n_nominal"],
}


def passes(
    data: dict, lanes: int, steps: int, devices: int, shrink=(), twin_order: str = "cost"
) -> dict:
    """Both passes of the section on ``devices`` queues: per pass the utilisation,
    the lane-steps and the devices' spread (max / mean of their lane-steps)."""
    n = len(data["attempts_nominal"])
    orders = {
        "nominal": np.arange(n),
        "twin": np.argsort(TWIN_ORDER[twin_order](data), kind="stable")[::-1],
    }
    out = {}
    for name, order in orders.items():
        costs = np.asarray(data[f"attempts_{name}"], np.int64)
        per_device = [queue(costs[order[d::devices]], lanes, steps, shrink) for d in range(devices)]
        lane = np.array([p[0] for p in per_device], float)
        used = sum(p[1] for p in per_device)
        out[name] = {
            "utilisation": used / lane.sum(),
            "lane_steps": int(lane.sum()),
            "used_steps": int(used),
            "device_spread": float(lane.max() / lane.mean()),
        }
    return out


def cost(result: dict) -> float:
    """Lane-steps, a twin lane-step counted as two."""
    return result["nominal"]["lane_steps"] + 2 * result["twin"]["lane_steps"]


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--from", dest="source", default=None, help="a C output file to replay")
    ap.add_argument("--devices", type=int, default=2)
    ap.add_argument("--layouts", default="128:64,64:128,64:64,32:64,256:64")
    ap.add_argument("--shrink", default="", help="e.g. 64,32: widths of a narrowing tail")
    ap.add_argument("--twin-order", choices=sorted(TWIN_ORDER), default="cost")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    info = C.machine_info(benchmark="queue_model")
    C.print_info(info)
    if args.source:
        table = np.loadtxt(args.source)
        data = {c: table[:, i] for i, c in enumerate(c_compare.COLUMNS)}
    else:
        data = c_compare.run_c(c_compare.build(), "queue_model_c.txt", reps=1)["data"]
    layouts = [tuple(int(x) for x in v.split(":")) for v in args.layouts.split(",")]
    shrink = tuple(int(x) for x in args.shrink.split(",") if x)
    order = args.twin_order
    base = cost(passes(data, *DEFAULT, args.devices, twin_order=order))
    rows, out = [], {"info": info, "devices": args.devices, "twin_order": order, "layouts": {}}
    variants = [(lanes, steps, ()) for lanes, steps in layouts]
    if shrink:
        variants.append((*DEFAULT, shrink))
    for lanes, steps, narrow in variants:
        r = passes(data, lanes, steps, args.devices, narrow, order)
        whole = passes(data, lanes, 1, args.devices, narrow, order)  # no segment ends
        for name in ("nominal", "twin"):
            r[name]["lost_to_segment_ends"] = (
                r[name]["lane_steps"] - whole[name]["lane_steps"]
            ) / r[name]["lane_steps"]
            r[name]["lost_to_tail"] = 1 - r[name]["utilisation"] - r[name]["lost_to_segment_ends"]
        r["cost_vs_default"] = cost(r) / base
        key = f"{lanes}x{steps}" + (f" shrinking to {narrow}" if narrow else "")
        out["layouts"][key] = r
        rows.append(
            [
                key,
                r["nominal"]["utilisation"],
                r["twin"]["utilisation"],
                r["nominal"]["lost_to_segment_ends"],
                r["nominal"]["lost_to_tail"],
                r["twin"]["lost_to_segment_ends"],
                r["twin"]["lost_to_tail"],
                max(r["nominal"]["device_spread"], r["twin"]["device_spread"]),
                r["cost_vs_default"],
            ]
        )
    print(
        f"## The queue replayed on {args.devices} devices ({len(data['n_nominal'])} points, "
        f"the twin pass sorted by the nominal solve's {order!r} order)"
    )
    print(
        C.table(
            [
                "lanes x steps",
                "nominal util.",
                "twin util.",
                "nominal: segment ends",
                "nominal: tail",
                "twin: segment ends",
                "twin: tail",
                "device spread",
                "lane-steps vs 128x64",
            ],
            rows,
        )
    )
    C.save_json(args.json, out)


if __name__ == "__main__":
    main()
