"""Several monitors folded into one solve (the nominal solve's reductions plus those an
indicator asks for, see ``AbstractMonitoringIndicator``)."""

from __future__ import annotations

from ..numerics import AbstractMonitor

__all__ = ["MonitorTuple"]


class MonitorTuple(AbstractMonitor):
    """The monitors ``monitors`` side by side; the accumulator is the tuple of theirs.

    Each monitor sees the state the previous one's ``adjust_state`` returned.
    """

    monitors: tuple[AbstractMonitor, ...]

    def init(self, t0, y0, args):
        return tuple(m.init(t0, y0, args) for m in self.monitors)

    def update(self, acc, t0, t1, y0, y1_raw, y1, args):
        return tuple(
            m.update(a, t0, t1, y0, y1_raw, y1, args)
            for m, a in zip(self.monitors, acc, strict=True)
        )

    def adjust_state(self, acc, t0, t1, y1, args):
        out = []
        for m, a in zip(self.monitors, acc, strict=True):
            a, y1 = m.adjust_state(a, t0, t1, y1, args)
            out.append(a)
        return tuple(out), y1
