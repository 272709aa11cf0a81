"""Progress reporting for long sweeps: points done, rate, ETA and a status summary."""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping
from typing import TextIO

__all__ = ["Progress", "format_counts"]


def format_counts(counts: Mapping[str, int]) -> str:
    """``"ok 98, max_steps_reached 2"``: the non-zero counts (``"ok 0"`` when empty)."""
    items = [f"{k} {v}" for k, v in counts.items() if v]
    return ", ".join(items) if items else "no points"


def _duration(seconds: float) -> str:
    seconds = max(0.0, float(seconds))
    if seconds < 100:
        return f"{seconds:.0f} s"
    minutes, s = divmod(round(seconds), 60)
    hours, m = divmod(minutes, 60)
    return f"{hours}h{m:02d}m" if hours else f"{m}m{s:02d}s"


class Progress:
    """Counts finished points and prints ``done/total, rate, ETA`` to ``stream``.

    On a terminal one line (with a bar) is rewritten in place, at most every
    ``refresh`` seconds. In a non-interactive log (a file, a batch job's stderr) a line
    is printed after the first chunk (compilation done, first rate), then at most every
    ``log_interval`` seconds, and once at the end, so logs stay short. ``enabled=False``
    prints nothing.

    The rate and ETA count only points computed since :meth:`start` (points already in a
    store when a sweep is resumed are counted as done, not as speed).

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
        self.start(total, initial=initial, announce=False)

    def start(self, total: int, *, initial: int = 0, announce: bool = True) -> None:
        """Reset: ``total`` points, ``initial`` of them already done (not timed)."""
        self.total = int(total)
        self.done = int(initial)
        self._initial = self.done
        self._t0 = time.perf_counter()
        self._last_print = -float("inf")
        if announce and self.enabled and self._initial:
            self._emit(
                f"[{self.label}] resuming: {self._initial}/{self.total} points already done",
                final=True,
            )

    @property
    def rate(self) -> float:
        """Points per second since :meth:`start`."""
        elapsed = time.perf_counter() - self._t0
        new = self.done - self._initial
        return new / elapsed if elapsed > 0 and new > 0 else 0.0

    def line(self) -> str:
        elapsed = time.perf_counter() - self._t0
        rate = self.rate
        left = self.total - self.done
        eta = _duration(left / rate) if rate > 0 else "?"
        frac = self.done / self.total if self.total else 1.0
        bar = ""
        if self.interactive:
            width = 20
            filled = min(width, int(frac * width))
            bar = "|" + "#" * filled + " " * (width - filled) + "| "
        return (
            f"[{self.label}] {bar}{self.done}/{self.total} points ({100 * frac:.0f}%), "
            f"{rate:.3g} points/s, elapsed {_duration(elapsed)}, ETA {eta}"
        )

    def _emit(self, text: str, *, final: bool) -> None:
        if self.interactive:
            print("\r" + text + "\x1b[K", end="\n" if final else "", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)

    def update(self, n: int) -> None:
        """``n`` more points done."""
        self.done += int(n)
        if not self.enabled:
            return
        now = time.perf_counter()
        finished = self.done >= self.total
        interval = self.refresh if self.interactive else self.log_interval
        # The first update always prints (``_last_print`` starts at -inf).
        if finished or now - self._last_print >= interval:
            self._emit(self.line(), final=finished)
            self._last_print = now

    def finish(self, summary: str = "") -> None:
        """Print the closing line (``summary``, e.g. counts per status)."""
        if not self.enabled:
            return
        if self.done < self.total:  # ended early (e.g. waiting for other processes)
            self._emit(self.line(), final=True)
        if summary:
            self._emit(f"[{self.label}] {summary}", final=True)

    def __call__(self, n: int, total: int | None = None) -> None:
        self.update(n)
