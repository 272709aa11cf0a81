"""Monitors: reductions accumulated inside the solver loop."""

from ._divergence import DivergenceMonitor as DivergenceMonitor
from ._window import (
    WindowMonitor as WindowMonitor,
    close_stick_statistics as close_stick_statistics,
)
