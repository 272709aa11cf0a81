"""Progress reporting for long sweeps: points done, rate and ETA on stderr."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress"]


class Progress:
    """Counts finished points and prints ``done/total, rate, ETA``.

    On a terminal the line is rewritten in place; in a non-interactive log one line is
    printed at most every ``log_interval`` seconds (and at the end), so logs stay short.
    ``enabled=False`` prints nothing.
    """

    def __init__(
        self,
        total: int,
        *,
        enabled: bool = True,
        label: str = "stickslip_jax",
        stream: TextIO | None = None,
        log_interval: float = 30.0,
        initial: int = 0,
    ):
        self.total = int(total)
        self.done = int(initial)
        self.enabled = bool(enabled)
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.log_interval = float(log_interval)
        self.interactive = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.perf_counter()
        self._initial = self.done
        self._last_print = -float("inf")

    def line(self) -> str:
        elapsed = time.perf_counter() - self._t0
        new = self.done - self._initial
        rate = new / elapsed if elapsed > 0 else 0.0
        left = self.total - self.done
        eta = f"{left / rate:.0f} s" if rate > 0 else "?"
        pct = 100.0 * self.done / self.total if self.total else 100.0
        return (
            f"[{self.label}] {self.done}/{self.total} points ({pct:.0f}%), "
            f"{rate:.1f} points/s, elapsed {elapsed:.0f} s, ETA {eta}"
        )

    def update(self, n: int) -> None:
        self.done += int(n)
        if not self.enabled:
            return
        now = time.perf_counter()
        finished = self.done >= self.total
        if self.interactive:
            end = "\n" if finished else ""
            print("\r" + self.line(), end=end, file=self.stream, flush=True)
        elif finished or now - self._last_print >= self.log_interval:
            print(self.line(), file=self.stream, flush=True)
            self._last_print = now

    def __call__(self, n: int, total: int | None = None) -> None:
        self.update(n)
