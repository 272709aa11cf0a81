"""Progress reporting for long sweeps: a ``tqdm.auto`` bar of points, rate and ETA.

``tqdm.auto`` shows a widget in Jupyter and a bar on a terminal; in a log (a file, a
batch job's stderr) each report is one plain line, at most one every ``log_interval``
seconds. The rate and ETA exclude JAX's compilation: the time spent tracing, lowering
and compiling (JAX's ``/jax/core/compile/*`` duration events) since the bar started is
taken out of its elapsed time, so the first report of a run gives the speed of the
computation, not of the compiler.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Mapping
from typing import TextIO

__all__ = ["Progress", "compile_seconds", "format_counts"]


def format_counts(counts: Mapping[str, int]) -> str:
    """``"ok 98, max_steps_reached 2"``: the non-zero counts (``"no points"`` when none)."""
    items = [f"{k} {v}" for k, v in counts.items() if v]
    return ", ".join(items) if items else "no points"


_COMPILE_EVENTS = (
    "/jax/core/compile/jaxpr_trace_duration",
    "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "/jax/core/compile/backend_compile_duration",
)
_compile_intervals: list[list[float]] = []  # disjoint [start, end], sorted
_listening = [False]
_lock = threading.Lock()


def _on_duration(event: str, duration: float, **_) -> None:
    if event in _COMPILE_EVENTS:
        end = time.perf_counter()
        lo, hi = end - float(duration), end
        with _lock:
            keep = []
            for a, b in _compile_intervals:
                if b < lo or a > hi:
                    keep.append([a, b])
                else:  # overlapping: merge
                    lo, hi = min(lo, a), max(hi, b)
            keep.append([lo, hi])
            keep.sort()
            _compile_intervals[:] = keep


def compile_seconds() -> float:
    """Wall-clock seconds JAX has spent tracing, lowering and compiling in this process
    since the first call of this function (a listener on JAX's monitoring events).

    The device queue traces in the calling thread and compiles one executable per device
    in its worker threads at the same time, so each event is taken as the interval of
    wall time it ended, and the result is the length of their union: compilations that
    run in parallel count once (a sum would count them once per device and make the
    rate too high).
    """
    with _lock:
        if not _listening[0]:
            import jax.monitoring

            jax.monitoring.register_event_duration_secs_listener(_on_duration)
            _listening[0] = True
        return sum(b - a for a, b in _compile_intervals)


class _LogLines:
    """A file for tqdm that turns each redraw (``"\\r" + line``) into one plain line."""

    def __init__(self, stream: TextIO):
        self.stream = stream

    def write(self, text: str) -> None:
        line = text.replace("\r", "").rstrip()
        if line:
            print(line, file=self.stream, flush=True)

    def flush(self) -> None:
        self.stream.flush()


class Progress:
    """Counts finished points on a ``tqdm.auto`` bar: done/total, points/s and ETA.

    On a terminal the bar is redrawn at most every ``refresh`` seconds, in Jupyter it is
    a widget. In a non-interactive ``stream`` (a file, a batch job's stderr) a line is
    printed when the bar starts, after the first chunk (compilation done, first rate),
    then at most every ``log_interval`` seconds and once at the end, so logs stay short.
    ``enabled=False`` prints nothing (and still counts).

    The rate and ETA count only points computed after the first report since
    :meth:`start` (points already in a store when a sweep is resumed, and the first
    chunk, whose time is mostly compilation, count as done, not as speed) and leave out
    the time JAX spends compiling later (:func:`compile_seconds`; e.g. the second pass
    of a two-pass sweep).

    Used as the ``on_chunk(n, total)`` callback of the chunk loop, which also calls
    :meth:`start` (points to do, points already done) and :meth:`finish` (a summary
    line, e.g. the number of points per status).
    """

    def __init__(
        self,
        total: int,
        *,
        enabled: bool = True,
        label: str = "stickslip_jax",
        stream: TextIO | None = None,
        log_interval: float = 30.0,
        refresh: float = 0.2,
        initial: int = 0,
    ):
        self.enabled = bool(enabled)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.log_interval = float(log_interval)
        self.refresh = float(refresh)
        self.interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._bar = None
        self.start(total, initial=initial, announce=False)

    def start(self, total: int, *, initial: int = 0, announce: bool = True) -> None:
        """Reset: ``total`` points, ``initial`` of them already done (not timed)."""
        self.close()
        self.total = int(total)
        self.done = int(initial)
        self._initial = self.done
        self._updates = 0
        if announce and self.enabled and self._initial:
            self._print(
                f"[{self.label}] resuming: {self._initial}/{self.total} points already done"
            )

    def _print(self, text: str) -> None:
        if self._bar is not None:
            self._bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def _open(self):
        if self._bar is None and self.enabled:
            from tqdm.auto import tqdm

            self._bar = tqdm(
                total=self.total,
                initial=self.done,
                desc=self.label,
                unit="points",
                smoothing=0,  # rate = points since the start / elapsed time
                mininterval=self.refresh if self.interactive else self.log_interval,
                maxinterval=self.refresh if self.interactive else self.log_interval,
                file=self.stream if self.interactive else _LogLines(self.stream),
                dynamic_ncols=self.interactive,
                ascii=None if self.interactive else True,
                leave=True,
            )
            self._compiled = compile_seconds()
        return self._bar

    def _exclude_compilation(self) -> None:
        seconds = compile_seconds()
        bar = self._bar
        bar.start_t = min(bar.start_t + seconds - self._compiled, bar._time())
        # tqdm's close() draws nothing when the last draw precedes start_t.
        bar.last_print_t = max(bar.last_print_t, bar.start_t)
        self._compiled = seconds

    @property
    def rate(self) -> float:
        """Points per second since :meth:`start`, compilation excluded."""
        bar = self._bar
        if bar is None:
            return 0.0
        self._exclude_compilation()
        elapsed = bar._time() - bar.start_t
        new = self.done - self._initial
        return new / elapsed if elapsed > 0 and new > 0 else 0.0

    def update(self, n: int) -> None:
        """``n`` more points done."""
        bar = self._open()
        self.done += int(n)
        if bar is None:
            return
        self._exclude_compilation()
        bar.update(int(n))
        self._updates += 1
        if self._updates == 1:
            # The first chunk's time is mostly compilation: time from its end on.
            bar.initial = bar.n
            self._initial = self.done
            bar.start_t = bar.last_print_t = bar._time()
            bar.refresh()

    def finish(self, summary: str = "") -> None:
        """Close the bar and print ``summary`` (e.g. counts per status)."""
        if not self.enabled:
            return
        if self.done < self.total or self._bar is not None:
            self._open()
            self.close()
        if summary:
            print(f"[{self.label}] {summary}", file=self.stream, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._exclude_compilation()
            self._bar.close()
            self._bar = None

    def __call__(self, n: int, total: int | None = None) -> None:
        self.update(n)
