"""Monitors: reductions accumulated inside the solver loop."""

from ._combined import MonitorTuple as MonitorTuple
from ._divergence import DivergenceMonitor as DivergenceMonitor
from ._maxima import (
    MaximaMonitor as MaximaMonitor,
    chronological as chronological,
    step_maximum as step_maximum,
)
from ._window import (
    WindowMonitor as WindowMonitor,
    close_stick_statistics as close_stick_statistics,
)
