"""How the chunks of the section are scheduled: the same solves, four ways, one process.

Measures, on the paper's section (2040 points, full protocol, float64 defaults), in
one process with interleaved repetitions (the median of ``--reps`` runs each, so that
the machine's drift affects all variants alike):

1. ``split, one pass``: the library before `5a62873`: every chunk of ``2 x 128``
   points split across the devices with ``jax.shard_map`` (each device its own while
   loop, both waiting for the slower one at the end of the chunk), nominal and twin
   solve in one jitted function (``classify_batch``, the library's before the models
   redesign; rebuilt in ``_common.classify_batch``).
2. ``queue, one pass``: the same function, chunks of 128 handed to the first free device
   (``stickslip_jax.sweep.BatchRunner.map``).
3. ``queue, two passes unsorted``: ``nominal_batch`` then ``twin_batch`` in groups as
   the library, the twin solves in grid order (sorted by a key that is zero).
4. ``queue, two passes sorted``: the library (``sweep.CLASSIFY``): the twin solves of a
   group of 16 chunks sorted by the nominal step count.
5. ``per-device pipelines``: each device runs both passes of its own share of the chunks
   (``sweep.compute_group`` bound to one device).

Every variant's outputs are checked bit for bit against variant 1. Run with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` for both cores (how the main job
runs); on one device variant 1 is the plain chunk loop (chunks of 128).

    XLA_FLAGS=--xla_force_host_platform_device_count=2 python benchmarks/scheduling.py

``--quick``: the 8 x 8 sample of ``section.py --quick`` (t_end = 30) in chunks of 16,
one repetition: a smoke run, not a benchmark.
"""

from __future__ import annotations

import argparse
import sys
import time

import _common as C
import numpy as np
from section import Engine


def _split_runner(fn, devices):
    """The previous library's runner: one chunk split across ``devices`` (shard_map)."""
    import equinox as eqx
    import jax
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.asarray(devices), ("batch",))
    sharding = NamedSharding(mesh, PartitionSpec("batch"))

    @eqx.filter_jit
    def sharded(values, *context):
        dynamic, static = eqx.partition(context, eqx.is_array)

        def local(v, d):
            return fn(v, *eqx.combine(d, static))

        return jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(PartitionSpec("batch"), PartitionSpec()),
            out_specs=PartitionSpec("batch"),
            check_vma=False,
        )(values, dynamic)

    return sharded, sharding


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--chunk", type=int, default=None, help="points per device-chunk (128)")
    p.add_argument("--quick", action="store_true", help="8 x 8 sample, 1 rep (smoke run)")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    if args.chunk is None:
        args.chunk = 16 if args.quick else 128
    if args.quick:
        args.reps = 1

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from stickslip_jax import sweep

    jax.config.update("jax_enable_x64", True)
    dt = np.dtype("float64")
    devices = jax.local_devices()
    nd = len(devices)
    # The section, protocol and numerics exactly as section.py builds them.
    eng = Engine(quick=args.quick)
    pts, n = eng.grid.points, eng.grid.size
    context = eng.context
    info = C.machine_info(
        benchmark="scheduling",
        grid=f"{'quick sample of the ' if args.quick else ''}section ({n} points)",
        devices=nd,
        chunk=args.chunk,
    )
    C.print_info(info)

    classify_batch = C.classify_batch()
    split_fn, split_sharding = _split_runner(classify_batch, devices)

    def split_one_pass():
        size = args.chunk * nd
        out = []
        for s, e in sweep.iter_chunks(n, size):
            values = sweep.chunk_values(pts, s, e, size, dt)
            if nd > 1:
                values = jax.device_put(values, split_sharding)
                o = split_fn(values, *context)
            else:
                o = classify_batch(values, *context)
            out.append({k: np.asarray(v)[: e - s] for k, v in o.items()})
        return {k: np.concatenate([o[k] for o in out]) for k in out[0]}

    def library(fn):
        def run():
            return sweep.run_chunks(eng.sweep(args.chunk, fn), pts)

        return run

    @eqx.filter_jit
    def nominal_unsorted(values, *context):
        out = sweep.nominal_batch(values, *context)
        return {**out, "zero": jnp.zeros_like(out["n_steps"])}

    def per_device_pipelines():
        import threading

        bounds = list(sweep.iter_chunks(n, args.chunk))
        results = {}

        def work(i, d):
            with jax.enable_x64(True):
                mine = bounds[i::nd]
                pieces = sweep.compute_group(eng.sweep(args.chunk, devices=(d,)), pts, mine)
                for b, piece in zip(mine, pieces, strict=True):
                    results[b] = piece

        ths = [threading.Thread(target=work, args=(i, d)) for i, d in enumerate(devices)]
        for t in ths:
            t.start()
        for t in ths:
            t.join()
        return {k: np.concatenate([results[b][k] for b in bounds]) for k in results[bounds[0]]}

    variants = {
        "per-device pipelines": per_device_pipelines,
        "split, one pass (before)": split_one_pass,
        "queue, one pass": library(classify_batch),
        "queue, two passes unsorted": library(
            sweep.TwoPassBatch(nominal_unsorted, sweep.twin_batch, "zero")
        ),
        "queue, two passes sorted (library)": library(sweep.CLASSIFY),
    }
    ref = None
    first = {}
    same = {}
    for name, fn in variants.items():
        t = time.perf_counter()
        out = fn()
        first[name] = time.perf_counter() - t
        if ref is None:
            ref = out
        same[name] = all(np.array_equal(out[k], ref[k], equal_nan=True) for k in ref)
    times = {k: [] for k in variants}
    for _ in range(args.reps):
        for name, fn in variants.items():
            t = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t)
    base = float(np.median(times["split, one pass (before)"]))
    rows = []
    for name in variants:
        med = float(np.median(times[name]))
        rows.append(
            [
                name,
                f"{med:.3f}",
                ", ".join(f"{x:.2f}" for x in times[name]),
                f"{base / med:.3f}",
                f"{first[name]:.1f}",
                "yes" if same[name] else "NO",
            ]
        )
    print()
    print(
        C.table(
            [
                "variant",
                "median [s]",
                "runs [s]",
                "speed-up vs before",
                "first call [s]",
                "bit-identical",
            ],
            rows,
        )
    )
    C.save_json(
        args.json,
        {
            "info": info,
            "times": times,
            "first_call_s": first,
            "bit_identical": same,
        },
    )
    return 0 if all(same.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
