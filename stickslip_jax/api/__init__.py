"""The public functions: classify_grid, classify_points, simulate, amplitudes,
sensitivity_map and the agreement of indicators."""

from ._agreement import Agreement as Agreement, indicator_agreement as indicator_agreement
from ._amplitude_options import DEFAULT_SMOOTHING as DEFAULT_SMOOTHING
from ._amplitudes import amplitudes as amplitudes
from ._arguments import Execution as Execution
from ._classify import (
    PAPER_SECTION_T01 as PAPER_SECTION_T01,
    PAPER_SECTION_T02 as PAPER_SECTION_T02,
    classify_grid as classify_grid,
    paper_axis as paper_axis,
)
from ._points import classify_points as classify_points
from ._sensitivity import sensitivity_map as sensitivity_map
from ._simulate import simulate as simulate
