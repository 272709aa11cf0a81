"""The chunk files of a Zarr store: their encoding, and the damage found in them.

**Encoding** (:func:`variable_encoding`): a variable's Zarr chunks are the blocks, an
integer variable's fill value is one no point takes (:func:`int_fill_value`), and
every chunk file carries a CRC-32 checksum of its data (a ``crc32`` filter, checked by
Zarr whenever it reads the chunk: a truncated file otherwise decodes to garbage
without an error).

**Damage**, found block by block. Every variable of a done block has its chunk file
(written with ``write_empty_chunks=True``, so even a block of fill values has it). A
done block is **damaged** when a chunk file of one of its variables is missing or
fails its checksum (truncated or changed outside stickslip_jax: Zarr writes every
chunk file through a temporary file and a rename). A damaged block is never used and
never rewritten automatically: the
:class:`~stickslip_jax.io.StoreDamageError` names the block's ``done`` marker
(``PATH/stickslip_jax/done/I.J``); deleting it marks the block not done, and the same
``classify_grid`` call recomputes it and rewrites all of its chunk files.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from ._store import StoreDamageError

__all__ = [
    "CHECKSUM",
    "damage_error",
    "done_marker",
    "int_fill_value",
    "missing_files",
    "unreadable",
    "variable_encoding",
]

#: The checksum filter of every variable (the ``id`` of a numcodecs codec).
CHECKSUM: str = "crc32"


def int_fill_value(dtype: np.dtype, attrs: Mapping) -> int:
    """The fill value of an integer variable: one that no point takes, so that the
    points not computed yet read as missing (NaN in ``xr.open_zarr``), not as a valid
    flag or count: -1 for signed integers (every flag, status and count is at least 0;
    the dtype's minimum if the variable declares -1 a flag value), the dtype's maximum
    for unsigned ones."""
    info = np.iinfo(dtype)
    if info.min == 0:
        return int(info.max)
    flags = {int(v) for v in np.ravel(attrs.get("flag_values", []))}
    return -1 if -1 not in flags else int(info.min)


def variable_encoding(var, chunks: tuple[int, ...]) -> dict:
    """The Zarr encoding of the template's variable ``var`` (an ``xr.Variable``):
    ``chunks``, the checksum filter, and for an integer variable its fill value."""
    import numcodecs

    encoding = {"chunks": chunks, "filters": [numcodecs.get_codec({"id": CHECKSUM})]}
    if var.dtype.kind in "iu":
        encoding["_FillValue"] = var.dtype.type(int_fill_value(var.dtype, var.attrs))
    return encoding


def _chunk_key(at: tuple[int, ...], trailing: int) -> str:
    """The Zarr (format 2, ``.`` separated) key of the chunk at block position ``at``
    of a variable with ``trailing`` whole trailing dimensions."""
    parts = (*at, *([0] * trailing))
    return ".".join(str(int(p)) for p in parts) if parts else "0"


def missing_files(store, blocks: Iterable[int]) -> dict[int, str]:
    """``block -> what is missing`` for the ``blocks`` of ``store`` (a
    :class:`~stickslip_jax.io.ZarrStore`) with a chunk file of a variable missing; one
    listing per variable, whatever the number of blocks."""
    blocks = sorted(blocks)
    found: dict[int, list[str]] = {}
    for name, trailing in store.variable_ndims().items():
        try:
            names = set(os.listdir(store.path / name))
        except FileNotFoundError:
            names = set()
        for i in blocks:
            key = _chunk_key(store.block_position(i), trailing)
            if key not in names:
                found.setdefault(i, []).append(f"{name}/{key}")
    return {i: "chunk file(s) missing: " + ", ".join(v[:4]) for i, v in found.items()}


def unreadable(store, blocks: Iterable[int]) -> dict[int, str]:
    """``block -> why`` for the ``blocks`` of ``store`` with a chunk of a variable that
    cannot be read or fails its checksum (reads every variable of the blocks)."""
    arrays = store.arrays()
    bad: dict[int, str] = {}
    for i in sorted(blocks):
        region = store.slices(i)
        for name, array in arrays.items():
            try:
                np.asarray(array[region])
            except Exception as e:  # numcodecs / zarr raise many kinds
                bad[i] = f"{name}: {type(e).__name__}: {e}"
                break
    return bad


def damage_error(store, problems: Mapping[int, str]) -> StoreDamageError:
    """The :class:`~stickslip_jax.io.StoreDamageError` naming the damaged blocks
    ``problems`` (``block -> why``) of ``store`` and the ``done`` markers to delete to
    recompute them."""
    items = sorted(problems.items())
    shown = "; ".join(f"block {i}: {why}" for i, why in items[:5])
    files = [store.done_file(i) for i, _ in items]
    listed = ", ".join(repr(str(f)) for f in files[:10]) + (", ..." if len(files) > 10 else "")
    return StoreDamageError(
        f"{len(items)} block(s) of Zarr store {str(store.path)!r} are damaged ({shown}"
        f"{'; ...' if len(items) > 5 else ''}). Zarr writes every chunk file through a "
        "temporary file and a rename, so they were truncated, changed or deleted outside "
        "stickslip_jax. Nothing was deleted and nothing damaged was used; delete the "
        f"blocks' done marker(s) {listed} (all of them in this error's "
        "`delete_to_repair`) and call again with the same arguments to recompute them.",
        files,
    )


def done_marker(path: Path, group: str, at: tuple[int, ...]) -> Path:
    """The ``done`` chunk file of the block at position ``at``."""
    return Path(path) / group / "done" / _chunk_key(at, 0)
