"""Sweep: the parameter grid, chunks of vmapped batches, devices and progress."""

from ._batch import (
    BYTES_PER_POINT as BYTES_PER_POINT,
    CPU_CHUNK_POINTS as CPU_CHUNK_POINTS,
    FIRST_PASS_SHARE as FIRST_PASS_SHARE,
    MIN_CHUNK_POINTS as MIN_CHUNK_POINTS,
    SORT_GROUP_CHUNKS as SORT_GROUP_CHUNKS,
    Sweep as Sweep,
    chunk_size_for as chunk_size_for,
    compute_group as compute_group,
    default_max_chunk_points as default_max_chunk_points,
    run_chunks as run_chunks,
)
from ._chunks import (
    Outputs as Outputs,
    chunk_values as chunk_values,
    groups as groups,
    iter_chunks as iter_chunks,
    status_counts as status_counts,
)
from ._devices import (
    BatchRunner as BatchRunner,
    batch_runner as batch_runner,
    default_devices as default_devices,
    sharded_call as sharded_call,
)
from ._grid import (
    Grid as Grid,
    make_grid as make_grid,
    make_points as make_points,
    template_of as template_of,
)
from ._passes import (
    CLASSIFY as CLASSIFY,
    CLASSIFY_QUEUED as CLASSIFY_QUEUED,
    SEGMENT_STEPS as SEGMENT_STEPS,
    QueueBatch as QueueBatch,
    TwoPassBatch as TwoPassBatch,
    classify_batch as classify_batch,
    nominal_batch as nominal_batch,
    nominal_queue as nominal_queue,
    twin_batch as twin_batch,
    twin_queue as twin_queue,
)
from ._progress import Progress as Progress, format_counts as format_counts
