"""Shared helpers of the benchmark scripts: machine record, timers, peak RSS, tables, and
the sweep context of ``classify_grid`` for the scripts that drive its engine directly.

Not part of the library; imported by the scripts in this folder as ``_common``. It
imports no JAX at module level (the scipy and C scripts run without it).
"""

from __future__ import annotations

import functools
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BUILD = HERE / "build"


def cpu_model() -> str:
    """The CPU model name from ``/proc/cpuinfo`` (or ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def git_commit() -> str:
    """``git rev-parse HEAD`` of the repository, with ``+dirty`` for local changes."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return head + ("+dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def library_changes() -> str:
    """Uncommitted changes to the package sources (they are what the benchmark ran)."""
    try:
        out = subprocess.run(
            ["git", "status", "--porcelain", "--", "stickslip_jax"],
            cwd=REPO,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    files = [line[3:] for line in out if line.strip()]
    return ", ".join(files) if files else "none"


def versions() -> dict[str, str]:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for name in ("jax", "jaxlib", "diffrax", "equinox", "numpy", "scipy", "stickslip_jax"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            pass
    return out


def machine_info(**extra) -> dict[str, object]:
    """What every benchmark records: machine, commit, versions, load, plus ``extra``."""
    info: dict[str, object] = {
        "cpu_model": cpu_model(),
        "cores": usable_cores(),
        "platform": platform.platform(),
        "commit": git_commit(),
        "uncommitted_library_changes": library_changes(),
        "load_average_1_5_15": [round(x, 2) for x in os.getloadavg()],
        **versions(),
    }
    try:
        import jax

        info["jax_devices"] = [str(d) for d in jax.devices()]
    except Exception:  # jax not importable: plain scripts (scipy, C) still run
        pass
    info.update(extra)
    return info


def print_info(info: dict[str, object], stream=None) -> None:
    stream = sys.stdout if stream is None else stream
    print("## machine and configuration", file=stream)
    for k, v in info.items():
        print(f"- {k}: {v}", file=stream)
    print(file=stream)


def peak_rss_mib() -> float:
    """Peak resident set size of this process so far [MiB].

    ``VmHWM`` of ``/proc/self/status`` (reset by ``exec``, unlike ``ru_maxrss``, which a
    subprocess inherits from its parent on Linux); ``ru_maxrss`` where there is no /proc.
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def rss_mib() -> float:
    """Current resident set size [MiB] (``VmRSS``), NaN where there is no /proc."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


@dataclass
class Timing:
    """Wall and CPU (all threads of the process) seconds of each repetition."""

    wall: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    @property
    def median(self) -> float:
        return statistics.median(self.wall)

    @property
    def median_cpu(self) -> float:
        return statistics.median(self.cpu)

    @property
    def min(self) -> float:
        return min(self.wall)

    def as_dict(self) -> dict[str, object]:
        return {
            "wall_s": self.wall,
            "cpu_s": self.cpu,
            "median_wall_s": self.median,
            "median_cpu_s": self.median_cpu,
            "min_wall_s": self.min,
        }


def diffrax_statistics(fn: Callable[[], object]) -> list[dict[str, int]]:
    """diffrax's step statistics (``num_steps``, ``num_accepted_steps``, ...) of every
    ``diffrax.diffeqsolve`` that ``fn()`` calls, in call order (run ``fn`` eagerly: the
    statistics of a traced solve are not numbers)."""
    import diffrax

    stats: list[dict[str, int]] = []
    original = diffrax.diffeqsolve

    def recording(*args, **kwargs):
        sol = original(*args, **kwargs)
        stats.append({k: int(v) for k, v in sol.stats.items() if k.startswith("num_")})
        return sol

    diffrax.diffeqsolve = recording
    try:
        fn()
    finally:
        diffrax.diffeqsolve = original
    return stats


def timed(fn: Callable[[], object]) -> tuple[object, float, float]:
    """``(result, wall seconds, CPU seconds)`` of ``fn()``; ``fn`` must be synchronous."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def repeat(fn: Callable[[], object], reps: int) -> tuple[object, Timing]:
    t = Timing()
    out = None
    for _ in range(reps):
        out, w, c = timed(fn)
        t.wall.append(w)
        t.cpu.append(c)
    return out, t


def table(headers: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """A Markdown table."""

    def fmt(x):
        if isinstance(x, float):
            if x != 0 and (abs(x) >= 1e5 or abs(x) < 1e-3):
                return f"{x:.3g}"
            return f"{x:.3f}" if abs(x) < 10 else f"{x:.1f}"
        return str(x)

    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(fmt(x) for x in r) + " |" for r in rows]
    return "\n".join(lines)


def save_json(path: str | os.PathLike | None, payload: dict) -> None:
    if path is None:
        return
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(payload, indent=2, default=float))
    print(f"results written to {path}")


# --------------------------------------------------------------------------------------
# classify_grid's engine, for the scripts that time or instrument it directly
# --------------------------------------------------------------------------------------


def sweep_context(
    system=None,
    *,
    dtype="float64",
    solver=None,
    indicators=("twin",),
    **protocol,
) -> tuple:
    """``(template, protocol, numerics)`` as ``classify_grid`` builds them for ``system``
    (default the paper's ``TwoMassBelt``): ``protocol`` holds ``Protocol`` keywords
    (``t_end``, ``t_transient``, ...), the numerics are the defaults of ``dtype``
    (optionally another ``solver``). The context of ``stickslip_jax.sweep.Sweep``; call
    it inside ``jax.enable_x64(dtype == float64)``, as the sweep must run."""
    import numpy as np

    from stickslip_jax import models
    from stickslip_jax.indicators import CORE_VARIABLES, resolve_indicators
    from stickslip_jax.numerics import Numerics, Protocol, resolve_numerics, resolve_protocol
    from stickslip_jax.sweep import template_of

    system = models.TwoMassBelt() if system is None else system
    dt = np.dtype(dtype)
    prot = Protocol(**protocol)
    resolved = resolve_indicators(
        indicators,
        t_transient=prot.t_transient,
        t_end=prot.t_end,
        dtype=dt,
        reserved=[v.name for v in CORE_VARIABLES],
    )
    numerics = resolve_numerics(Numerics(solver=solver, dtype=dt.name), resolved)
    return template_of(system), resolve_protocol(prot, system, dt), numerics


@functools.cache
def classify_batch():
    """The one-pass batch function (the library's ``classify_batch`` before the models
    redesign): ``classify_point`` vmapped over a chunk's parameter ``values`` in one
    jitted function, ``(values, template, protocol, numerics) -> outputs``; same results
    as the library's two passes. Built on first use (one object, so its compilations
    and ``batch_runner`` are cached)."""
    import equinox as eqx
    import jax

    from stickslip_jax.indicators import classify_point
    from stickslip_jax.models import with_parameters

    @eqx.filter_jit
    def classify_batch(values, template, protocol, numerics):
        def one(v):
            return classify_point(with_parameters(template, v), protocol, numerics)

        return jax.vmap(one)(values)

    return classify_batch
