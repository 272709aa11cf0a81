"""All local devices: one chunk's batch split across every JAX device of this process.

With more than one local device the batch axis of the chunk is sharded over a 1-D
``jax.sharding.Mesh`` (axis ``"batch"``) and the vmapped solve runs under
``jax.shard_map``: every device integrates its own slice with its own ``while_loop``,
so a device whose points finish early does not wait for the others at every step (as it
would if XLA's SPMD partitioner kept the vmapped loop in lock step). Every point's
computation is the same as on one device, so the results are identical.

The chunk is padded to a multiple of the device count by the chunk loop (repeating its
last point). Protocol and numerics are replicated. On a single device the batch
function is called as it is.

Multi-host: each process shards over its own ``jax.local_devices()`` only; the sweep
itself is split between processes by chunk ownership in the store (see
``stickslip_jax._store``), so no cross-host communication is needed.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

__all__ = ["AXIS", "BatchRunner", "batch_runner"]

#: Name of the mesh axis the batch is split over.
AXIS = "batch"


class BatchRunner:
    """A batch function bound to devices.

    - ``fn``: the callable ``(params, protocol, numerics) -> outputs``, leading axis the
      batch.
    - ``n_devices``: batch sizes must be a multiple of it.
    - ``sharding``: where to put the batch (``None`` on a single device).
    """

    def __init__(self, fn: Callable, devices: tuple[jax.Device, ...]):
        self.devices = devices
        self.n_devices = len(devices)
        if self.n_devices == 1:
            self.fn = fn
            self.sharding = None
        else:
            mesh = Mesh(np.asarray(devices), (AXIS,))
            self.sharding = NamedSharding(mesh, PartitionSpec(AXIS))
            self.fn = _shard_mapped(fn, mesh)

    def padded_size(self, size: int) -> int:
        """``size`` rounded up to a multiple of the device count."""
        return -(-int(size) // self.n_devices) * self.n_devices

    def __call__(self, params, protocol, numerics):
        return self.fn(params, protocol, numerics)


def _shard_mapped(fn: Callable, mesh: Mesh) -> Callable:
    @eqx.filter_jit
    def sharded(params, protocol, numerics):
        # Arrays go through shard_map (replicated); the rest (solver, static fields)
        # is closed over.
        dynamic, static = eqx.partition((protocol, numerics), eqx.is_array)

        def local(p, d):
            pr, nu = eqx.combine(d, static)
            return fn(p, pr, nu)

        return jax.shard_map(
            local,
            mesh=mesh,
            in_specs=(PartitionSpec(AXIS), PartitionSpec()),
            out_specs=PartitionSpec(AXIS),
            # diffrax's loops mix replicated and per-device values freely; every value
            # here is per-device, so the varying-axes check is switched off.
            check_vma=False,
        )(params, dynamic)

    return sharded


@functools.lru_cache(maxsize=32)
def _cached_runner(fn: Callable, devices: tuple[jax.Device, ...]) -> BatchRunner:
    return BatchRunner(fn, devices)


def batch_runner(fn: Callable, devices: Sequence[jax.Device] | None = None) -> BatchRunner:
    """``fn`` over ``devices`` (default: ``jax.local_devices()``), cached per pair.

    The cache keeps one compiled sharded function per ``(fn, devices)``, so repeated
    sweeps do not recompile; pass the same ``fn`` object each time (a fresh lambda
    per call recompiles on more than one device).
    """
    devs = tuple(jax.local_devices() if devices is None else devices)
    if not devs:
        raise ValueError("`devices` must name at least one JAX device.")
    return _cached_runner(fn, devs)
