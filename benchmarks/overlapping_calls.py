"""Issue 13: can one compiled program over all CPU devices deal work dynamically?

A dynamic deal between XLA CPU devices (section AL: a slowed core delays the even split
of the queue's program) would cost a compile per device if each device ran its own
program (section AO: a compiled program cannot run on another device). One program over
all devices (``jax.shard_map``, as the library's queue) could still deal dynamically if
two calls of it overlapped: call ``k`` keeps device 0 busy (device 1 gets no work),
call ``k + 1``, dispatched at once, keeps device 1 busy; if the second call's part on
device 1 starts while the first call's part on device 0 runs, the host can hand each
device its next share of the points as soon as that device is free.

This script times a ``shard_map`` of a ``while_loop`` whose trip count is per device:

- ``one``: a call with ``(N, 0)`` steps (device 0 busy, device 1 idle);
- ``both``: ``(N, N)`` (both busy, one call);
- ``pipelined``: ``(N, 0)`` and ``(0, N)`` dispatched back to back, then waited for:
  about ``one`` if the calls overlap, ``2 * one`` if they run one after the other;
- ``threaded``: the two calls of ``pipelined``, each from its own thread (as the
  library's chunk path dispatches);
- ``separate``: the same two loops as two single-device programs (one compiled for each
  device, as the chunk path's worker threads use), dispatched back to back, and
  ``separate_threaded`` each from its own thread; ``separate_one`` is one of them.

Usage::

    python benchmarks/overlapping_calls.py --rounds 8 --json benchmarks/build/overlap.json
"""

from __future__ import annotations

import argparse
import os
import statistics
import threading
import time

os.environ["XLA_FLAGS"] = (
    os.environ.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=2"
).strip()
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import _common as C
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec


def _loop(n, x):
    def cond(c):
        return c[0] < n[0]

    def step(c):
        i, y = c
        return i + 1, jnp.sin(y) * 1.0000001 + 0.1

    return jax.lax.while_loop(cond, step, (jnp.int32(0), x))[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--steps", type=int, default=3_000_000)
    parser.add_argument("--json", default=None)
    a = parser.parse_args()
    devices = jax.devices()[:2]
    mesh = Mesh(np.array(devices), ("d",))
    sharding = NamedSharding(mesh, PartitionSpec("d"))
    spec = PartitionSpec("d")
    program = jax.jit(jax.shard_map(_loop, mesh=mesh, in_specs=(spec, spec), out_specs=spec))
    x = jax.device_put(jnp.ones((2, 64)), sharding)
    single = jax.jit(_loop)
    xs = [jax.device_put(jnp.ones((1, 64)), d) for d in devices]

    def shard_call(s0, s1):
        return program(jax.device_put(jnp.array([s0, s1], jnp.int32), sharding), x)

    def single_call(d, s):
        return single(jax.device_put(jnp.array([s], jnp.int32), devices[d]), xs[d])

    n = a.steps
    shard_call(10, 10).block_until_ready()
    for d in (0, 1):
        single_call(d, 10).block_until_ready()

    def threaded(*calls):
        out = [None] * len(calls)

        def run(k):
            out[k] = jax.block_until_ready(calls[k]())

        threads = [threading.Thread(target=run, args=(k,)) for k in range(len(calls))]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        return out

    cases = {
        "one": lambda: shard_call(n, 0),
        "both": lambda: shard_call(n, n),
        "pipelined": lambda: (shard_call(n, 0), shard_call(0, n)),
        "threaded": lambda: threaded(lambda: shard_call(n, 0), lambda: shard_call(0, n)),
        "separate_one": lambda: single_call(0, n),
        "separate": lambda: (single_call(0, n), single_call(1, n)),
        "separate_threaded": lambda: threaded(lambda: single_call(0, n), lambda: single_call(1, n)),
    }
    times = {name: [] for name in cases}
    for _ in range(a.rounds):
        for name, fn in cases.items():
            t = time.perf_counter()
            jax.block_until_ready(fn())
            times[name].append(time.perf_counter() - t)
    info = C.machine_info(rounds=a.rounds, steps=n)
    C.print_info(info)
    median = {name: statistics.median(v) for name, v in times.items()}
    rows = [
        [name, f"{median[name]:.3f}", f"{min(v):.3f}", f"{max(v):.3f}"] for name, v in times.items()
    ]
    print(C.table(["case", "median [s]", "min [s]", "max [s]"], rows))
    print(
        f"pipelined / one: {median['pipelined'] / median['one']:.2f}, threaded / one: "
        f"{median['threaded'] / median['one']:.2f} (1 if two calls of one program overlap, "
        "2 if they run one after the other); separate / separate_one: "
        f"{median['separate'] / median['separate_one']:.2f}, separate_threaded / "
        f"separate_one: {median['separate_threaded'] / median['separate_one']:.2f}"
    )
    C.save_json(a.json, {"info": info, "times": times, "median": median})


if __name__ == "__main__":
    main()
