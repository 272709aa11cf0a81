"""How the chunks of the section are scheduled: the same solves, four ways, one process.

Measures, on the paper's section (2040 points, full protocol, float64 defaults), in
one process with interleaved repetitions (the median of ``--reps`` runs each, so that
the machine's drift affects all variants alike):

1. ``split, one pass``: the library before `5a62873`: every chunk of ``2 x 128``
   points split across the devices with ``jax.shard_map`` (each device its own while
   loop, both waiting for the slower one at the end of the chunk), nominal and twin
   solve in one jitted function (``_batch.classify_batch``).
2. ``queue, one pass``: the same function, chunks of 128 handed to the first free device
   (``_sharding.BatchRunner.map``).
3. ``queue, two passes unsorted``: ``nominal_batch`` then ``twin_batch`` in groups as
   the library, the twin solves in grid order (sorted by a key that is zero).
4. ``queue, two passes sorted``: the library (``_batch.CLASSIFY``): the twin solves of a
   group of 16 chunks sorted by the nominal step count.

Every variant's outputs are checked bit for bit against variant 1. Run with
``XLA_FLAGS=--xla_force_host_platform_device_count=2`` for both cores (how the main job
runs); on one device variant 1 is the plain chunk loop (chunks of 128).

    XLA_FLAGS=--xla_force_host_platform_device_count=2 python benchmarks/scheduling.py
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
    def sharded(params, protocol, numerics):
        dynamic, static = eqx.partition((protocol, numerics), eqx.is_array)

        def local(p, d):
            pr, nu = eqx.combine(d, static)
            return fn(p, pr, nu)

        return jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(PartitionSpec("batch"), PartitionSpec()),
            out_specs=PartitionSpec("batch"),
            check_vma=False,
        )(params, dynamic)

    return sharded, sharding


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--reps", type=int, default=5)
    p.add_argument("--chunk", type=int, default=128, help="points per device-chunk")
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)

    import equinox as eqx
    import jax
    import jax.numpy as jnp

    from stickslip_jax import _batch

    jax.config.update("jax_enable_x64", True)
    dt = np.dtype("float64")
    devices = jax.local_devices()
    nd = len(devices)
    # The section, protocol and numerics exactly as section.py builds them.
    eng = Engine(quick=False)
    pts, n = eng.grid.points, eng.grid.size
    protocol, numerics = eng.protocol, eng.numerics
    info = C.machine_info(
        benchmark="scheduling", grid=f"section ({n} points)", devices=nd, chunk=args.chunk
    )
    C.print_info(info)

    split_fn, split_sharding = _split_runner(_batch.classify_batch, devices)

    def split_one_pass():
        size = args.chunk * nd
        out = []
        for s, e in _batch.iter_chunks(n, size):
            prm = _batch.chunk_params(pts, s, e, size, dt)
            if nd > 1:
                prm = jax.device_put(prm, split_sharding)
                o = split_fn(prm, protocol, numerics)
            else:
                o = _batch.classify_batch(prm, protocol, numerics)
            out.append({k: np.asarray(v)[: e - s] for k, v in o.items()})
        return {k: np.concatenate([o[k] for o in out]) for k in out[0]}

    def library(fn):
        def run():
            return _batch.run_chunks(
                pts, protocol, numerics, chunk_size=args.chunk, dtype=dt, fn=fn
            )

        return run

    @eqx.filter_jit
    def nominal_unsorted(params, protocol, numerics):
        out = _batch.nominal_batch(params, protocol, numerics)
        return {**out, "zero": jnp.zeros_like(out["n_steps"])}

    def per_device_pipelines():
        import threading

        from stickslip_jax._sharding import batch_runner

        bounds = list(_batch.iter_chunks(n, args.chunk))
        results = {}

        def work(i, d):
            with jax.enable_x64(True):
                runners = tuple(
                    batch_runner(f, (d,)) for f in (_batch.nominal_batch, _batch.twin_batch)
                )
                mine = bounds[i::nd]
                pieces = _batch._compute_group(
                    _batch.CLASSIFY, runners, pts, mine, args.chunk, protocol, numerics, dt
                )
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
        "queue, one pass": library(_batch.classify_batch),
        "queue, two passes unsorted": library(
            _batch.TwoPassBatch(nominal_unsorted, _batch.twin_batch, "zero")
        ),
        "queue, two passes sorted (library)": library(_batch.CLASSIFY),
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
