"""Benchmark of issue 14: the Zarr store against the netCDF folder, a simulated 10^7-point
Zarr store, and the section on a two-worker Dask ``LocalCluster`` against the local run.

**Stores (``--part stores``).** The real store code path of ``classify_grid(store=...)``
on the cube v0 x T01 x T02 = 40 x 51 x 51 (104,040 points, chunks of 128), with the
computation replaced by outputs of a computed sample (the section's first 256 points at
``t_end = 20``, cycled over the cube's points), so that only the store is timed:
``compute_group`` is patched in the store loops. For each kind: the run (template,
per-chunk writes), time per chunk, store size and file count, the open time
(``xr.open_zarr`` lazy / ``combine_store`` for the folder), and the resume time (the
same call again on the complete store: nothing computed, everything read).

**10^7 points (``--part big``).** A Zarr store of 1000 x 10000 points (chunks of 128:
78,125 blocks) gets its template and ``--regions`` blocks spread over the grid; times
of the template, per region, ``open_zarr`` and ``store_status``, against the cube's.

**Cluster (``--part cluster``).** ``classify_grid()`` on the paper's section (2040
points, full protocol) into a Zarr store, locally (one process, this machine's XLA CPU
devices) and on ``LocalCluster(n_workers=2, threads_per_worker=1, processes=True)``
(each worker one JAX process); cold (compilation) and warm (a second store), results
checked bit for bit.

Usage::

    python benchmarks/stores.py --part stores big cluster --json benchmarks/build/stores.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from pathlib import Path

import _common as C
import numpy as np


def du(path: Path) -> tuple[int, int]:
    size = files = 0
    for root, _, names in os.walk(path):
        for n in names:
            size += os.path.getsize(os.path.join(root, n))
            files += 1
    return size, files


def fake_compute(pool):
    """A ``compute_group`` that returns ``pool``'s outputs cycled over the points."""
    n_pool = len(next(iter(pool.values())))

    def compute_group(sweep, points, bounds, report=None):
        # A point's index in the grid decides its fake outputs (any order, any chunks).
        pieces = []
        for s, e in bounds:
            key = (np.asarray(points["v0"][s:e]) * 1000 + points["T01"][s:e]).astype(np.int64)
            idx = key % n_pool
            pieces.append({k: v[idx] for k, v in pool.items()})
            if report is not None:
                report(e - s)
        return pieces

    return compute_group


def part_stores(args, out):
    import xarray as xr

    import stickslip_jax as ss
    import stickslip_jax.io._resume as resume
    import stickslip_jax.io._zarr_run as zrun

    kw = {"t_end": 20.0, "t_transient": 10.0, "chunk_size": 128}
    v0, t0 = ss.paper_axis("v0"), ss.paper_axis("T01")
    sample = ss.classify_grid(v0=v0[:8], T01=t0[:32], T02=19.62, **kw)
    names = [n for n in sample.data_vars]
    pool = {}
    for n in names:
        a = sample[n].values
        pool[n] = a.reshape(256, *a.shape[2:])
    fake = fake_compute(pool)
    resume.compute_group = fake
    zrun.compute_group = fake
    cube = {"v0": v0, "T01": t0, "T02": t0}
    root = C.BUILD / "stores"
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    rows = []
    for kind, path in (("netCDF folder", root / "cube"), ("Zarr", root / "cube.zarr")):
        t = time.perf_counter()
        ds = ss.classify_grid(**cube, **kw, store=path)
        run = time.perf_counter() - t
        st = ss.store_status(path)
        size, files = du(path)
        t = time.perf_counter()
        if kind == "Zarr":
            lazy = xr.open_zarr(path)
            opened = time.perf_counter() - t
            t = time.perf_counter()
            loaded = lazy.load()
            load = time.perf_counter() - t
        else:
            loaded = ss.combine_store(path)
            opened = load = time.perf_counter() - t
        t = time.perf_counter()
        again = ss.classify_grid(**cube, **kw, store=path)
        resumed = time.perf_counter() - t
        for x in (loaded, again):
            assert np.array_equal(x.divergence.values, ds.divergence.values, equal_nan=True)
        rows.append(
            {
                "kind": kind,
                "chunks": st.n_chunks,
                "run_s": run,
                "per_chunk_ms": 1e3 * run / st.n_chunks,
                "size_mib": size / 2**20,
                "files": files,
                "open_s": opened,
                "load_s": load,
                "resume_s": resumed,
            }
        )
        print(rows[-1], flush=True)
    out["stores"] = rows


def part_big(args, out):
    import xarray as xr

    import stickslip_jax as ss
    import stickslip_jax.io._resume as resume
    import stickslip_jax.io._zarr_run as zrun
    from stickslip_jax.io import ZarrStore

    kw = {"t_end": 20.0, "t_transient": 10.0, "chunk_size": 128}
    sample = ss.classify_grid(v0=[1.0, 2.5], T01=[10.0, 30.0], T02=19.62, **kw)
    pool = {n: sample[n].values.reshape(4, *sample[n].shape[2:]) for n in sample.data_vars}
    fake = fake_compute(pool)
    resume.compute_group = zrun.compute_group = fake
    grid = {"v0": np.linspace(0.1, 4.0, 1000), "T01": np.linspace(0.0, 50.0, 10000)}
    path = C.BUILD / "stores" / "big.zarr"
    shutil.rmtree(path, ignore_errors=True)
    # Half a job array's process: the template, then every k-th block of process 0.
    n_blocks = 1000 * 79  # block_shape((1000, 10000), 128) = (1, 128): 79 per row
    count = max(1, n_blocks // args.regions)
    t = time.perf_counter()
    try:
        ss.classify_grid(
            **grid, T02=19.62, **kw, store=path, process_index=0, process_count=count, wait=0
        )
    except ss.StoreIncompleteError:
        pass
    total = time.perf_counter() - t
    st = ss.store_status(path)
    regions = len(st.done)
    config = ZarrStore.read_config(path)
    t = time.perf_counter()
    ZarrStore(path, config, writable=False).present()
    present = time.perf_counter() - t
    t = time.perf_counter()
    lazy = xr.open_zarr(path)
    opened = time.perf_counter() - t
    t = time.perf_counter()
    lazy.divergence.isel(v0=slice(0, 10)).load()
    part = time.perf_counter() - t
    size, files = du(path)
    # The template alone: a second store, no regions (process 0 of n_blocks + 1 owns none).
    path2 = C.BUILD / "stores" / "template.zarr"
    shutil.rmtree(path2, ignore_errors=True)
    t = time.perf_counter()
    try:
        ss.classify_grid(
            **grid,
            T02=19.62,
            **kw,
            store=path2,
            process_index=n_blocks,
            process_count=n_blocks + 1,
            wait=0,
        )
    except ss.StoreIncompleteError:
        pass
    template = time.perf_counter() - t
    row = {
        "points": 10**7,
        "blocks": st.n_chunks,
        "regions_written": regions,
        "template_call_s": template,
        "regions_call_s": total,
        "per_region_ms": 1e3 * (total - template) / max(1, regions),
        "store_status_s": None,
        "present_s": present,
        "open_zarr_s": opened,
        "load_10_rows_s": part,
        "size_mib": size / 2**20,
        "files": files,
    }
    t = time.perf_counter()
    ss.store_status(path)
    row["store_status_s"] = time.perf_counter() - t
    print(row, flush=True)
    out["big"] = row


def part_cluster(args, out):
    import distributed

    import stickslip_jax as ss

    root = C.BUILD / "stores"
    root.mkdir(parents=True, exist_ok=True)
    rows = {}

    def run(label, suffix=".zarr", **kw):
        path = None if suffix is None else root / f"{label}{suffix}"
        if path is not None:
            shutil.rmtree(path, ignore_errors=True)
        t = time.perf_counter()
        ds = ss.classify_grid(store=path, **kw)
        rows[label] = time.perf_counter() - t
        print(label, f"{rows[label]:.1f} s", flush=True)
        return ds

    local = run("local_cold")
    run("local_warm")
    run("local_no_store_warm", suffix=None)
    run("local_folder_warm", suffix="")
    run("local_warm_again")
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as lc,
        distributed.Client(lc) as client,
    ):
        cold = run("cluster_cold", client=client)
        warm = run("cluster_warm", client=client)
    for ds in (cold, warm):
        for n in local.data_vars:
            assert np.array_equal(ds[n].values, local[n].values, equal_nan=True), n
    rows["identical"] = True
    rows["warm_ratio_cluster_over_local"] = rows["cluster_warm"] / rows["local_warm"]
    rows["warm_ratio_zarr_over_no_store"] = rows["local_warm"] / rows["local_no_store_warm"]
    rows["warm_ratio_folder_over_no_store"] = (
        rows["local_folder_warm"] / rows["local_no_store_warm"]
    )
    print(rows, flush=True)
    out["cluster"] = rows


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--part", nargs="+", default=["stores", "big", "cluster"])
    p.add_argument("--regions", type=int, default=2000, help="regions of the 10^7 store")
    p.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    out = {"machine": C.machine_info(parts=args.part)}
    C.print_info(out["machine"])
    for part in args.part:
        {"stores": part_stores, "big": part_big, "cluster": part_cluster}[part](args, out)
    out["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
