"""Sweep: the parameter grid, chunks of vmapped batches, devices and progress."""

from ._batch import (
    BYTES_PER_POINT as BYTES_PER_POINT,
    CLASSIFY as CLASSIFY,
    CPU_CHUNK_POINTS as CPU_CHUNK_POINTS,
    FIRST_PASS_SHARE as FIRST_PASS_SHARE,
    SORT_GROUP_CHUNKS as SORT_GROUP_CHUNKS,
    Outputs as Outputs,
    Sweep as Sweep,
    TwoPassBatch as TwoPassBatch,
    chunk_size_for as chunk_size_for,
    chunk_values as chunk_values,
    compute_group as compute_group,
    default_max_chunk_points as default_max_chunk_points,
    groups as groups,
    iter_chunks as iter_chunks,
    nominal_batch as nominal_batch,
    run_chunks as run_chunks,
    status_counts as status_counts,
    twin_batch as twin_batch,
)
from ._devices import (
    BatchRunner as BatchRunner,
    batch_runner as batch_runner,
    default_devices as default_devices,
)
from ._grid import Grid as Grid, make_grid as make_grid, template_of as template_of
from ._progress import Progress as Progress, format_counts as format_counts
