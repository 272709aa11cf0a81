"""Numerics: the regularised vector field, the sticking projection, the straight-line
Runge-Kutta step, the projected diffrax solver and its options."""

from ._controller import (
    STEPS_PER_TIME_SCALE as STEPS_PER_TIME_SCALE,
    max_step as max_step,
)
from ._field import (
    Args as Args,
    can_hold as can_hold,
    forces_of as forces_of,
    point_field as point_field,
    positions as positions,
    project as project,
    vector_field as vector_field,
    velocities as velocities,
)
from ._hermite import (
    hermite_extrema as hermite_extrema,
    hermite_value as hermite_value,
    refined_max as refined_max,
    soft_max as soft_max,
)
from ._options import (
    DEFAULT_ATOL as DEFAULT_ATOL,
    DEFAULT_BAND as DEFAULT_BAND,
    DEFAULT_MAX_STEPS as DEFAULT_MAX_STEPS,
    DEFAULT_RTOL as DEFAULT_RTOL,
    Numerics as Numerics,
    Protocol as Protocol,
    Regularisation as Regularisation,
    ResolvedNumerics as ResolvedNumerics,
    ResolvedProtocol as ResolvedProtocol,
    check_resolvable as check_resolvable,
    is_real_number as is_real_number,
    positive_number as positive_number,
    protocol_config as protocol_config,
    resolve_dtype as resolve_dtype,
    resolve_numerics as resolve_numerics,
    resolve_protocol as resolve_protocol,
)
from ._queue import QueueStats as QueueStats, queued_solves as queued_solves
from ._rk import (
    invalidate_fsal as invalidate_fsal,
    rk_step as rk_step,
    straight_line_capable as straight_line_capable,
)
from ._segments import (
    SegmentState as SegmentState,
    continue_lanes as continue_lanes,
    continue_segments as continue_segments,
    finish_segments as finish_segments,
    fresh_segments as fresh_segments,
    segment_steps_for as segment_steps_for,
)
from ._smooth import (
    smooth_field as smooth_field,
    smooth_initial_state as smooth_initial_state,
)
from ._solver import (
    STATUS_MEANINGS as STATUS_MEANINGS,
    AbstractMonitor as AbstractMonitor,
    AbstractWrappingSolver as AbstractWrappingSolver,
    NullMonitor as NullMonitor,
    ProjectedSolver as ProjectedSolver,
    SolveOutput as SolveOutput,
    solve_copies as solve_copies,
    status_of as status_of,
    step_checks as step_checks,
)
