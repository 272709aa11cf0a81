"""JAX's CPU devices and compilation cache, configured when the package is imported
(importing this module does it).

**All cores by default.** A JAX CPU device runs a computation on one core, and
``classify_grid`` shares its chunks between all local devices, so on a CPU the package
asks JAX for one CPU device per available core (``jax_num_cpu_devices``) when it is
imported before JAX's backend has started: a script or a notebook that calls
``classify_grid`` uses every core with nothing set by hand (on the paper's section,
2 cores: 2.9x faster than one device; benchmarks/RESULTS.md, section N). Results do not
depend on the number of devices (bit for bit; tests/test_sharding.py).

- ``STICKSLIP_JAX_CPU_DEVICES``: ``auto`` (default: the cores available to the process),
  a number, or ``off`` (leave JAX's setting alone).
- A device count the user chose is kept: ``jax.config.update("jax_num_cpu_devices", N)``
  or ``XLA_FLAGS=--xla_force_host_platform_device_count=N`` before the import.
- If JAX has already started with one CPU device on a machine with more cores (a JAX
  computation ran before the import), a warning says so once, with the line that
  fixes it.

On a GPU or TPU machine the CPU devices are not used by default (sweeps run on the
default backend's devices); the setting costs nothing there.

**Compilation cache.** JAX's persistent compilation cache keeps compiled executables
across processes, so that a new process (a notebook kernel, the next run of a script)
does not compile the sweep again: ``STICKSLIP_JAX_COMPILATION_CACHE`` is a directory
(default ``~/.cache/stickslip_jax/jax``) or ``off``; a cache the user configured
(``jax_compilation_cache_dir`` / ``JAX_COMPILATION_CACHE_DIR``) is kept.

**Vector width.** XLA's CPU backend vectorises its kernels for 256-bit registers unless
told otherwise. The programs of the package's sweeps on CPU devices (``classify_grid``'s
passes, ``simulate``'s chunks: the top-level programs of ``sweep._devices``) are compiled
with ``xla_cpu_prefer_vector_width=512`` instead (:func:`compiler_options`,
``jax.jit(..., compiler_options=...)``: nothing else of the process changes). On an
AVX-512 machine the paper's section took 0.93x the time with it, with the same results
bit for bit (benchmarks/RESULTS.md, section W); on an AVX2 CPU without 512-bit
registers, 0.94-0.96x the time with 256-bit vectors (one core; section AB).
``STICKSLIP_JAX_VECTOR_WIDTH``: ``512`` (default), ``256``, ``128`` or ``off`` (XLA's
own choice); an ``--xla_cpu_prefer_vector_width`` in the user's ``XLA_FLAGS`` is kept.

**Memory maps.** On Linux, XLA maps the machine code of every compiled program into the
process in small pieces (three maps per kernel: about 650 per pass of ``classify_grid``
on the CPU, 1300 per sweep configuration), and JAX keeps every compiled program of a
process; a process may hold at most ``vm.max_map_count`` maps (65530 by default), and
past it XLA's next compilation dies of a segmentation fault. So that a long notebook
session or test run that compiles many configurations does not crash,
:func:`keep_memory_maps` (called by ``classify_grid`` and ``simulate`` before they
compile) clears JAX's caches of compiled programs (``jax.clear_caches()``) when the
process holds more than ``MAP_SHARE`` of its limit, with a :class:`MemoryMapWarning`
once; the programs compile again when next used (from the persistent compilation
cache, when it is on). Raising the limit (``sysctl -w vm.max_map_count=262144``) keeps
more of them.
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import jax

__all__ = [
    "CACHE_ENV",
    "COMPILER_OPTIONS",
    "CPU_DEVICES_ENV",
    "MAP_SHARE",
    "VECTOR_WIDTH_ENV",
    "MemoryMapWarning",
    "available_cores",
    "compiler_options",
    "compiler_options_for",
    "configure",
    "keep_memory_maps",
    "memory_maps",
]

CPU_DEVICES_ENV = "STICKSLIP_JAX_CPU_DEVICES"
CACHE_ENV = "STICKSLIP_JAX_COMPILATION_CACHE"
VECTOR_WIDTH_ENV = "STICKSLIP_JAX_VECTOR_WIDTH"
_FLAG = "--xla_force_host_platform_device_count"
_VECTOR_FLAG = "xla_cpu_prefer_vector_width"
#: The settings of an environment variable that turn a setting off.
_OFF = ("off", "none", "no", "false", "")
_warned = False
_warned_maps = False

#: Share of the process's limit of memory maps (``vm.max_map_count``) above which
#: :func:`keep_memory_maps` clears JAX's caches of compiled programs.
MAP_SHARE: float = 0.75


class MemoryMapWarning(RuntimeWarning):
    """JAX's compiled programs came close to the process's limit of memory maps, and
    JAX's caches were cleared (see :func:`keep_memory_maps`)."""


def available_cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _requested() -> int | None:
    setting = os.environ.get(CPU_DEVICES_ENV, "auto").strip().lower()
    if setting in _OFF:
        return None
    if setting == "auto":
        return available_cores()
    try:
        n = int(setting)
    except ValueError:
        raise ValueError(
            f"{CPU_DEVICES_ENV} must be 'auto', 'off' or a positive integer, got {setting!r}."
        ) from None
    if n < 1:
        raise ValueError(f"{CPU_DEVICES_ENV} must be a positive integer, got {n}.")
    return n


def configure_cpu_devices() -> None:
    """Ask JAX for one CPU device per core (see the module docstring)."""
    global _warned
    n = _requested()
    if n is None:
        return
    user_set = jax.config.jax_num_cpu_devices != -1 or _FLAG in os.environ.get("XLA_FLAGS", "")
    if user_set:
        return
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backend has started: too late to change
        if (
            not _warned
            and n > 1
            and jax.default_backend() == "cpu"
            and jax.local_device_count() == 1
        ):
            _warned = True
            warnings.warn(
                f"JAX was started before stickslip_jax was imported, with one CPU device; "
                f"sweeps will use 1 of the {available_cores()} cores. Import stickslip_jax "
                f"before running anything with JAX, or put "
                f'`jax.config.update("jax_num_cpu_devices", {available_cores()})` right '
                "after `import jax` (and restart the kernel).",
                RuntimeWarning,
                stacklevel=3,
            )


def compiler_options() -> dict[str, str]:
    """The XLA options the package compiles its programs with (``jax.jit``'s
    ``compiler_options``): ``{"xla_cpu_prefer_vector_width": "512"}`` by default (see the
    module docstring), from ``STICKSLIP_JAX_VECTOR_WIDTH`` (``512``, ``256``, ``128`` or
    ``off``: none); none when the user's ``XLA_FLAGS`` set the vector width. Read when
    the package is imported (the programs are compiled with it)."""
    setting = os.environ.get(VECTOR_WIDTH_ENV, "512").strip().lower()
    if setting in _OFF or _VECTOR_FLAG in os.environ.get("XLA_FLAGS", ""):
        return {}
    if setting not in ("128", "256", "512"):
        raise ValueError(f"{VECTOR_WIDTH_ENV} must be 512, 256, 128 or 'off', got {setting!r}.")
    return {_VECTOR_FLAG: setting}


#: :func:`compiler_options` as read when the package was imported.
COMPILER_OPTIONS: dict[str, str] = compiler_options()


def compiler_options_for(devices) -> dict[str, str]:
    """The XLA options of a program compiled for ``devices``: :data:`COMPILER_OPTIONS`
    on CPU devices, none on others (GPU, TPU)."""
    if devices and all(d.platform == "cpu" for d in devices):
        return dict(COMPILER_OPTIONS)
    return {}


def configure_compilation_cache() -> None:
    """Turn JAX's persistent compilation cache on (see the module docstring)."""
    setting = os.environ.get(CACHE_ENV, "").strip()
    if setting.lower() == "off" or jax.config.jax_compilation_cache_dir:
        return
    path = (
        Path(setting).expanduser() if setting else Path.home() / ".cache" / "stickslip_jax" / "jax"
    )
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # no writable cache: compile as usual
    jax.config.update("jax_compilation_cache_dir", str(path))


def memory_maps() -> tuple[int, int] | None:
    """``(maps, limit)``: the memory maps this process holds and ``vm.max_map_count``
    (Linux); ``None`` where they cannot be read."""
    try:
        with open("/proc/self/maps", "rb") as f:
            used = f.read().count(b"\n")
        with open("/proc/sys/vm/max_map_count") as f:
            limit = int(f.read())
    except (OSError, ValueError):
        return None
    return used, limit


def keep_memory_maps(share: float = MAP_SHARE) -> bool:
    """Clear JAX's caches of compiled programs (``jax.clear_caches()``) if this process
    holds more than ``share`` of its limit of memory maps (see the module docstring);
    returns whether it did. ``share``: a number from 0 to 1. Call it outside any JAX
    transformation."""
    global _warned_maps
    if isinstance(share, bool) or not isinstance(share, int | float) or not 0 <= share <= 1:
        raise ValueError(f"`share` must be a number from 0 to 1, got {share!r}.")
    maps = memory_maps()
    if maps is None or maps[0] <= share * maps[1]:
        return False
    used, limit = maps
    jax.clear_caches()
    if not _warned_maps:
        _warned_maps = True
        warnings.warn(
            f"JAX's compiled programs hold {used} of this process's {limit} memory maps "
            "(vm.max_map_count); past the limit XLA's next compilation crashes. JAX's "
            "caches were cleared (programs compile again when next used). To keep more "
            "of them, raise the limit: `sudo sysctl -w vm.max_map_count=262144`.",
            MemoryMapWarning,
            stacklevel=3,
        )
    return True


def configure() -> None:
    configure_cpu_devices()
    configure_compilation_cache()


configure()  # when the package is imported, before anything runs on JAX
