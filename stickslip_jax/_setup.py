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
- If JAX has already started (a JAX computation ran before the import) with one CPU
  device on a machine with more cores, or without the loop option below, a warning says
  so once, with what fixes it.

On a GPU or TPU machine the CPU devices are not used by default (sweeps run on the
default backend's devices); the setting costs nothing there.

**Each step loop as one kernel.** XLA's CPU runtime runs a program as a sequence of
compiled kernels, and a ``while_loop`` runs its body's kernels (about 85 for a step of
``classify_grid``'s solves) one by one at every iteration, through a dispatcher that
took 13 % of a steady sweep on one core (benchmarks/RESULTS.md, section AD). XLA
compiles a whole while loop into one kernel instead when one iteration reads and writes
fewer bytes than ``xla_cpu_small_while_loop_byte_threshold`` (a backend option, 1024
bytes by default). When the package is imported before JAX's backend has started it
adds ``--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=16777216``
(16 MiB: every loop of a sweep up to 2048 lanes) to ``XLA_FLAGS``. The paper's section
then took 0.87-0.93x the time: 1.04-1.07x the OpenMP C reference on two cores instead
of 1.11x, and 0.99-1.05x C core for core (section AE). A loop with a library call inside
(a large matrix product, a sort, a scatter, a custom call) stays as it was. The option
is read once, when the backend starts, and holds for every JAX program of the process.
XLA compiles such a loop through its older emitter, which sums over two axes in another
order: the twin solve's error norm (two copies of the state) rounds differently, so the
twin's step sequence, and with it the twin divergence, moves within the solver's
tolerance (on the paper's section 122 of 4080 divergences, by at most 0.0067 at regular
points; no chaos flag, class or nominal result changed; section AE). A process that
started JAX before the import (the warning below) computes those values as before.

- ``STICKSLIP_JAX_LOOP_KERNELS``: ``on`` (default) or ``off`` (XLA's default).
- ``--xla_backend_extra_options`` in the user's ``XLA_FLAGS`` is kept as it is (add the
  option to it to keep this too).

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

import numbers
import os
import re
import warnings
from pathlib import Path

import jax

__all__ = [
    "CACHE_ENV",
    "COMPILER_OPTIONS",
    "CPU_DEVICES_ENV",
    "LOOP_KERNELS_ENV",
    "LOOP_KERNEL_BYTES",
    "MAP_SHARE",
    "VECTOR_WIDTH_ENV",
    "MemoryMapWarning",
    "available_cores",
    "compiler_options",
    "compiler_options_for",
    "compute_settings",
    "configure",
    "keep_memory_maps",
    "loop_kernel_flag",
    "memory_maps",
]

CPU_DEVICES_ENV = "STICKSLIP_JAX_CPU_DEVICES"
CACHE_ENV = "STICKSLIP_JAX_COMPILATION_CACHE"
VECTOR_WIDTH_ENV = "STICKSLIP_JAX_VECTOR_WIDTH"
LOOP_KERNELS_ENV = "STICKSLIP_JAX_LOOP_KERNELS"
#: ``xla_cpu_small_while_loop_byte_threshold`` as the package sets it: a while loop one
#: of whose iterations reads and writes fewer bytes is compiled as one kernel (the
#: twin solve's step loop of 128 lanes needs 1 MB; 16 MiB leaves room for 2048 lanes).
LOOP_KERNEL_BYTES: int = 16 * 2**20
_LOOP_OPTION = "xla_cpu_small_while_loop_byte_threshold"
_EXTRA_OPTIONS = "xla_backend_extra_options"
_FLAG = "--xla_force_host_platform_device_count"
_VECTOR_FLAG = "xla_cpu_prefer_vector_width"
#: The settings of an environment variable that turn a setting off.
_OFF = ("off", "none", "no", "false", "")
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


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge
    except ImportError:  # pragma: no cover - a JAX without the module
        return False
    started = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(started()) if started is not None else False


def configure_cpu_devices() -> str | None:
    """Ask JAX for one CPU device per core (see the module docstring). Returns what was
    missed, for the warning, when JAX had already started with one CPU device."""
    n = _requested()
    if n is None:
        return None
    user_set = jax.config.jax_num_cpu_devices != -1 or _FLAG in os.environ.get("XLA_FLAGS", "")
    if user_set:
        return None
    try:
        jax.config.update("jax_num_cpu_devices", n)
    except RuntimeError:  # the backend has started: too late to change
        if n > 1 and jax.default_backend() == "cpu" and jax.local_device_count() == 1:
            return (
                f"sweeps will use 1 of the {available_cores()} cores (or put "
                f'`jax.config.update("jax_num_cpu_devices", {available_cores()})` right '
                "after `import jax`)"
            )
    return None


def loop_kernel_flag() -> str | None:
    """The XLA flag that compiles each small while loop as one kernel (see the module
    docstring), from ``STICKSLIP_JAX_LOOP_KERNELS`` (``on`` or ``off``); ``None`` when
    off, or when the user's ``XLA_FLAGS`` set ``xla_backend_extra_options``."""
    setting = os.environ.get(LOOP_KERNELS_ENV, "on").strip().lower()
    if setting in _OFF:
        return None
    if setting not in ("on", "yes", "true"):
        raise ValueError(f"{LOOP_KERNELS_ENV} must be 'on' or 'off', got {setting!r}.")
    if _EXTRA_OPTIONS in os.environ.get("XLA_FLAGS", ""):
        return None
    return f"--{_EXTRA_OPTIONS}={_LOOP_OPTION}={LOOP_KERNEL_BYTES}"


def configure_loop_kernels() -> str | None:
    """Add :func:`loop_kernel_flag` to ``XLA_FLAGS`` before JAX's backend starts.
    Returns what was missed, for the warning, when the backend had already started."""
    flag = loop_kernel_flag()
    if flag is None:
        return None
    if _backend_started():
        if jax.default_backend() != "cpu":
            return None  # the sweeps run on an accelerator: the option does not apply
        return (
            "XLA runs the solvers' step loops kernel by kernel (about 1.1x slower on "
            "the CPU), and twin divergences differ slightly from those of a fresh "
            "process"
        )
    flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = f"{flags} {flag}".strip()
    return None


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
    real = isinstance(share, numbers.Real) and not isinstance(share, bool)
    if not real or not 0 <= share <= 1:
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


#: ``XLA_FLAGS`` once the package was imported: what JAX's backend starts (or started)
#: with, for :func:`compute_settings`.
_xla_flags = ""

#: XLA's own ``xla_cpu_small_while_loop_byte_threshold``.
_XLA_LOOP_BYTES = 1024


def compute_settings(devices) -> dict[str, object]:
    """What, besides the versions of the packages, decides the last bits of a sweep's
    results on ``devices`` (a store records it): the backend (``"cpu"``, ``"gpu"``, ...)
    and, on CPU devices, XLA's loop-kernel threshold in bytes
    (``xla_cpu_small_while_loop_byte_threshold``: :data:`LOOP_KERNEL_BYTES` as the
    package sets it, 1024 as XLA's default) and preferred vector width (``"default"``:
    XLA's own choice), both as this process compiles with them."""
    platforms = sorted({d.platform for d in devices})
    settings: dict[str, object] = {"backend": ",".join(platforms)}
    if platforms == ["cpu"]:
        loop = re.search(rf"{_LOOP_OPTION}=(\d+)", _xla_flags)
        width = re.search(rf"--{_VECTOR_FLAG}=(\d+)", _xla_flags)
        settings["xla_cpu_loop_kernel_bytes"] = int(loop[1]) if loop else _XLA_LOOP_BYTES
        settings["xla_cpu_vector_width"] = (
            width[1] if width else COMPILER_OPTIONS.get(_VECTOR_FLAG, "default")
        )
    return settings


def configure() -> None:
    """The setup at import: CPU devices, the loop kernels, the compilation cache (see
    the module docstring); one warning for what JAX, started before, kept from it."""
    global _xla_flags
    missed = [m for m in (configure_cpu_devices(), configure_loop_kernels()) if m]
    _xla_flags = os.environ.get("XLA_FLAGS", "")
    configure_compilation_cache()
    if missed:
        warnings.warn(
            "JAX was started before stickslip_jax was imported, so "
            + "; and ".join(missed)
            + ". Import stickslip_jax before running anything with JAX (in a notebook: "
            "restart the kernel, import it first).",
            RuntimeWarning,
            stacklevel=2,
        )


configure()  # when the package is imported, before anything runs on JAX
