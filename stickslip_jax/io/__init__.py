"""Results: the CF-style Dataset layout and the resumable stores (netCDF folder, Zarr)."""

from ._dataset import (
    REFERENCE as REFERENCE,
    build_dataset as build_dataset,
    global_attrs as global_attrs,
    grid_metadata as grid_metadata,
    oscillator_coord as oscillator_coord,
    parameter_coords as parameter_coords,
    variable_to_json as variable_to_json,
)
from ._resume import run_with_store as run_with_store, store_config as store_config
from ._status import (
    StoreStatus as StoreStatus,
    combine_store as combine_store,
    resume_chunk_size as resume_chunk_size,
    store_status as store_status,
)
from ._store import (
    ChunkStore as ChunkStore,
    StoreDamageError as StoreDamageError,
    StoreError as StoreError,
    StoreIncompleteError as StoreIncompleteError,
)
from ._zarr import ZarrStore as ZarrStore, block_shape as block_shape, is_zarr_path as is_zarr_path
from ._zarr_run import output_shapes as output_shapes, run_with_zarr as run_with_zarr
