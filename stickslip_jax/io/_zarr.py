"""Zarr stores: a sweep laid out as its final Dataset, written block by block.

A store whose path ends in ``.zarr`` is one Zarr (format 2) group::

    PATH/                     the Dataset: the grid's coordinates, the CF attributes,
                              every variable at its full shape (written first, as a
                              template, with no data: unwritten points read as the
                              fill value, NaN for floats and -1 for integers, which
                              ``xr.open_zarr`` masks as NaN)
    PATH/stickslip_jax/       the store's bookkeeping: ``done`` (1 per finished point,
                              same dims as the grid) and the configuration (JSON) with
                              its fingerprint, in the group's attributes

**Blocks.** The grid is cut into rectangular blocks of at most ``chunk_size`` points
(whole along the last axes, :func:`block_shape`), the Zarr chunks of every variable
are these blocks (the trailing dimensions, such as ``oscillator``, whole), and a block
is the sweep's unit of work: so no two writers ever share a Zarr chunk. A finished
block is written into its region (``to_zarr(region=...)``), then marked in ``done``;
a resumed run computes the blocks with a point not done.

**Atomicity.** Zarr writes every chunk through a temporary file and a rename; the
template is built in a temporary directory renamed into place. A kill at any moment
loses at most the blocks in flight (``done`` is written after the data). **Damage**
(a chunk file missing or failing its CRC-32 checksum) is found and refused, never used
(``_zarr_chunks.py``).

``xr.open_zarr(PATH)`` gives the result lazily, partial while a sweep runs (``done``:
``xr.open_zarr(PATH, group="stickslip_jax")``; points not computed yet are NaN in every
variable), with the in-memory Dataset's values once complete (its integer variables as
floats: xarray masks their fill value; :func:`~stickslip_jax.io.combine_store` gives
the Dataset itself, dtypes included).
"""

from __future__ import annotations

import errno
import json
import math
import os
import secrets
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from . import _files
from ._dataset import build_dataset, variable_from_json
from ._layout import config_axes
from ._store import StoreError, config_refusal
from ._zarr_chunks import damage_error, done_marker, missing_files, unreadable, variable_encoding

__all__ = [
    "GROUP",
    "ZARR_FORMAT",
    "ZarrStore",
    "block_shape",
    "is_new_store",
    "is_zarr_path",
    "require_zarr",
]

#: Name of the Zarr store layout (part of the configuration); version 2: integer fill
#: value -1 (was 0), a checksum in every chunk file, all chunk files written.
ZARR_FORMAT: str = "stickslip_jax zarr store"
ZARR_FORMAT_VERSION: int = 2
#: The group holding ``done`` and the configuration.
GROUP: str = "stickslip_jax"


def is_zarr_path(store) -> bool:
    """Whether ``store`` names a Zarr store (a path ending in ``.zarr``, any case)."""
    ok = isinstance(store, str | os.PathLike)
    return ok and str(os.fspath(store)).rstrip("/").lower().endswith(".zarr")


def is_new_store(path) -> bool:
    """Whether ``path`` is no store yet: absent, or an empty directory made beforehand
    (by hand, by a job script), which a new store's template is renamed over, as the
    netCDF folder store takes one."""
    return not os.path.exists(path) or (os.path.isdir(path) and not os.listdir(path))


def require_zarr():
    """The ``zarr`` module, or an ImportError naming the extra to install."""
    try:
        import zarr
    except ImportError as e:
        raise ImportError(
            "a Zarr store (store='....zarr') needs the zarr package: "
            "pip install 'stickslip_jax[zarr]' (or give a path without .zarr for the "
            "netCDF-folder store)."
        ) from e
    return zarr


def block_shape(shape: Sequence[int], chunk_size: int) -> tuple[int, ...]:
    """The block of at most ``chunk_size`` points: whole along the last axes, as many
    of them as fit, then as much of the next one as fits."""
    left, block = max(1, int(chunk_size)), []
    for n in reversed(shape):
        b = max(1, min(int(n), left))
        block.append(b)
        left = max(1, left // b)
    return tuple(reversed(block))


class ZarrStore:
    """A Zarr store bound to one sweep configuration (``config`` of
    :func:`~stickslip_jax.io.store_config`; its ``dataset`` entry gives the layout).

    ``outputs``: ``name -> (trailing shape, dtype)`` of the sweep's outputs, needed only
    to create the store (the template); ``writable=False`` opens an existing store;
    ``along``: the values of points given one by one (their coordinates along ``point``,
    needed to create the store or build its whole Dataset; ``io._layout``).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        config: Mapping,
        *,
        outputs: Mapping[str, tuple[tuple[int, ...], np.dtype]] | None = None,
        writable: bool = True,
        along: Mapping[str, np.ndarray] | None = None,
    ):
        self.zarr, self.path, self.along = require_zarr(), Path(path), along
        grid = config["grid"]
        self.dims = tuple(grid["axis_order"])
        self.axes = config_axes(grid)
        self.shape = tuple(len(a) for a in self.axes.values())
        layout = dict(config["layout"])
        self.block = block_shape(self.shape, layout["chunk_size"])
        self.counts = tuple(math.ceil(n / b) for n, b in zip(self.shape, self.block, strict=True))
        self.n_points = int(layout["n_points"])
        self.n_chunks = math.prod(self.counts)
        layout.update(block=list(self.block), n_chunks=self.n_chunks)
        self.config = _files.json_normal(
            {
                **config,
                "format": ZARR_FORMAT,
                "format_version": ZARR_FORMAT_VERSION,
                "layout": layout,
            }
        )
        self.fingerprint = _files.fingerprint(self.config)
        self._open(outputs, writable)

    # -- opening ----------------------------------------------------------------------

    def _open(self, outputs, writable: bool) -> None:
        path = self.path
        if path.exists() and not path.is_dir():
            raise StoreError(f"store path {str(path)!r} exists and is not a directory.")
        if not path.exists() or (is_new_store(path) and writable and outputs is not None):
            if not writable or outputs is None:
                raise StoreError(f"no store at {str(path)!r}.")
            self._create(outputs)
        stored = self.read_config(path, writing=writable)
        self.config = _files.as_recorded(stored, self.config)
        self.fingerprint = _files.fingerprint(self.config)
        if stored != self.config:
            raise config_refusal(path, stored, self.config)
        group = self._group("r+" if writable else "r")
        if group.attrs.get("fingerprint") != self.fingerprint:
            raise StoreError(
                f"the configuration of store {str(path)!r} has a wrong fingerprint "
                "(edited or damaged); refusing to use it."
            )
        self.done_array = group["done"]

    def _group(self, mode: str):
        return self.zarr.open_group(
            self.path / GROUP, mode=mode, zarr_format=2, use_consolidated=False
        )

    @staticmethod
    def read_config(path: str | os.PathLike, *, writing: bool = False) -> dict:
        """The configuration stored in the Zarr store ``path`` (a StoreError if none;
        ``writing``: the error says that the call refuses to write there)."""
        zarr = require_zarr()
        path = Path(path)
        if not path.exists():
            raise StoreError(f"no store at {str(path)!r} (no such directory).")
        if not (path / GROUP).is_dir():
            what = "is not a stickslip_jax Zarr store (no stickslip_jax group)"
            if path.is_dir() and not any(path.iterdir()):
                what = "is an empty directory, not a stickslip_jax Zarr store"
            elif (path / "manifest.json").is_file():
                what = (
                    "is a netCDF-folder store (it has a manifest.json), not a Zarr store: "
                    "a path ending in .zarr (in any case) names a Zarr store; rename the "
                    "folder to a name without .zarr to use it"
                )
            end = "; refusing to write into it." if writing else "."
            raise StoreError(f"{str(path)!r} {what}{end}")
        try:
            group = zarr.open_group(path / GROUP, mode="r", zarr_format=2, use_consolidated=False)
            config = json.loads(group.attrs["config_json"])
        except Exception as e:  # zarr raises many kinds
            raise StoreError(
                f"the configuration of Zarr store {str(path)!r} is unreadable ({e}); it "
                "was damaged outside stickslip_jax. Nothing was changed."
            ) from e
        if not (isinstance(config, dict) and config.get("format") == ZARR_FORMAT):
            raise StoreError(f"{str(path)!r} is not a stickslip_jax Zarr store.")
        return config

    def dataset(self, outputs: Mapping[str, np.ndarray], index: int | None = None) -> xr.Dataset:
        """The Dataset of block ``index`` (all points when ``None``) from its flat
        outputs, laid out as the final Dataset."""
        ds, axes, along = self.config["dataset"], self.axes, self.along
        if index is not None:  # a block to write: its coordinates are the template's
            axes = {k: a[s] for (k, a), s in zip(axes.items(), self.slices(index), strict=True)}
            along = {} if "points" in self.config["grid"] else None
        return build_dataset(
            axes,
            self.config["grid"]["scalars"],
            {k: tuple(v) for k, v in ds["parameters"].items()},
            outputs,
            [variable_from_json(v) for v in ds["variables"]],
            ds["attrs"],
            n=int(self.config["system"]["n"]),
            title=ds["title"],
            along=along,
        )

    def _create(self, outputs) -> None:
        """Write the template in a temporary directory, then rename it into place."""
        zarr = self.zarr
        parent = self.path.parent
        tmp = parent / f".{self.path.name}~{_files.host()}~{os.getpid()}~{secrets.token_hex(4)}"
        try:
            parent.mkdir(parents=True, exist_ok=True)
            empty = {
                name: np.broadcast_to(np.zeros((), dtype), (self.n_points, *trailing))
                for name, (trailing, dtype) in outputs.items()
            }
            # One lazy dask chunk per variable (nothing is computed or written: the
            # graph stays small for any size); the Zarr chunks are the blocks.
            plain = self.dataset(empty)  # its coordinates in memory: written here
            template = plain.chunk(dict.fromkeys(plain.dims, -1)).assign_coords(plain.coords)
            encoding = {
                name: variable_encoding(var, (*self.block, *var.shape[len(self.dims) :]))
                for name, var in template.data_vars.items()
            }
            template.to_zarr(
                tmp,
                mode="w-",
                compute=False,
                zarr_format=2,
                consolidated=True,
                encoding=encoding,
            )
            group = zarr.open_group(tmp / GROUP, mode="w-", zarr_format=2)
            done = group.create_array(
                "done", shape=self.shape, chunks=self.block, dtype="u1", fill_value=None
            )
            done.attrs.update(
                _ARRAY_DIMENSIONS=list(self.dims),
                long_name="point finished and stored",
                units="1",
                flag_values=[0, 1],
                flag_meanings="missing done",
            )
            group.attrs.update(
                format=ZARR_FORMAT,
                fingerprint=self.fingerprint,
                config_json=json.dumps(self.config, sort_keys=True),
            )
            zarr.consolidate_metadata(tmp, zarr_format=2)
        except BaseException as e:  # Ctrl-C or any error: no half-built template left
            shutil.rmtree(tmp, ignore_errors=True)
            if not isinstance(e, OSError):
                raise
            raise self.write_failure("the template", e) from e
        try:
            os.rename(tmp, self.path)
        except OSError:  # another process created it first: use theirs
            shutil.rmtree(tmp, ignore_errors=True)
            if not self.path.is_dir():
                raise

    def prepare_writes(self) -> None:
        """Before computing: check that the store is writable (fail before any work)."""
        try:
            os.unlink(_files.create_tmp(self.path / GROUP, "probe"))
        except OSError as e:
            raise self.write_failure("to the store", e) from e

    def write_failure(self, what: str, e: BaseException) -> OSError:
        code = e.errno if isinstance(e, OSError) and e.errno else errno.EIO
        where = self.path if self.path.is_dir() else self.path.parent
        try:
            free = shutil.disk_usage(where).free
        except OSError:
            free = None
        if code == errno.ENOSPC:
            advice = "free some disk space"
        elif code in (errno.EACCES, errno.EPERM, errno.EROFS):
            advice = "make the store writable (or copy it somewhere writable)"
        else:
            advice = "fix the cause"
        try:
            n_safe = len(self.present())
        except Exception:
            n_safe = 0
        space = f" ({free} bytes free there)" if free is not None else ""
        return OSError(
            code,
            f"cannot write {what} in store {str(self.path)!r}: {e}{space}. The {n_safe} "
            f"block(s) already in the store are intact; {advice}, then call again with "
            "the same arguments to resume.",
        )

    # -- blocks -----------------------------------------------------------------------

    def block_position(self, index: int) -> tuple[int, ...]:
        """Block ``index``'s position in the grid of blocks (blocks in C order)."""
        return tuple(int(j) for j in np.unravel_index(index, self.counts)) if self.counts else ()

    def done_file(self, index: int) -> Path:
        """The ``done`` marker of block ``index`` (deleting it marks the block not done)."""
        return done_marker(self.path, GROUP, self.block_position(index))

    def slices(self, index: int) -> tuple[slice, ...]:
        """The region of block ``index`` (blocks in C order over the block grid)."""
        at = self.block_position(index)
        return tuple(
            slice(int(j) * b, min((int(j) + 1) * b, n))
            for j, b, n in zip(at, self.block, self.shape, strict=True)
        )

    def points(self, index: int) -> np.ndarray:
        """Flat (C-order) indices of block ``index``'s points, in C order in the block."""
        ranges = [np.arange(s.start, s.stop) for s in self.slices(index)]
        if not ranges:
            return np.zeros(1, np.int64)
        mesh = np.meshgrid(*ranges, indexing="ij")
        return np.ravel_multi_index(mesh, self.shape).ravel().astype(np.int64)

    def done_mask(self) -> np.ndarray:
        """``done`` over the grid (bool), from the present blocks."""
        mask = np.zeros(self.shape, bool)
        for i in self.present():
            mask[self.slices(i)] = True
        return mask

    def present(self) -> set[int]:
        """Indices of the blocks whose points are all done.

        A block's ``done`` chunk is written once, all ones, after its data, and one Zarr
        chunk is one file (``done/I.J``): listing the folder finds them, at a cost that
        grows with the blocks done, not with the size of the grid.
        """
        found = set()
        with os.scandir(self.path / GROUP / "done") as entries:
            for entry in entries:
                parts = entry.name.split(".")
                if len(parts) == max(1, len(self.counts)) and all(p.isdigit() for p in parts):
                    at = tuple(int(p) for p in parts)
                    if self.counts and all(a < c for a, c in zip(at, self.counts, strict=True)):
                        found.add(int(np.ravel_multi_index(at, self.counts)))
                    elif not self.counts and at == (0,):
                        found.add(0)
        return found

    def has(self, index: int) -> bool:
        return self.done_file(index).exists()

    def write(self, index: int, outputs: Mapping[str, np.ndarray]) -> None:
        """Store block ``index`` (``outputs``: flat, in the order of :meth:`points`)."""
        ds = self.dataset(outputs, index)
        ds = ds.drop_vars(list(ds.coords))
        region = dict(zip(self.dims, self.slices(index), strict=True))
        try:
            write_region(ds, self.path, region)
            self.done_array[self.slices(index)] = 1
        except (OSError, PermissionError) as e:
            raise self.write_failure(f"block {index}", e) from e

    def arrays(self, names=None) -> dict:
        """``name -> Zarr array`` of the store's variables (of ``names``, default all)."""
        root = self.zarr.open_group(self.path, mode="r", zarr_format=2, use_consolidated=True)
        wanted = [v["name"] for v in self.config["dataset"]["variables"]]
        if names is not None:
            wanted = [n for n in wanted if n in set(names)]
        return {n: root[n] for n in wanted if n in root}

    def variable_ndims(self) -> dict[str, int]:
        """``name -> number of trailing dimensions`` of the store's variables."""
        return {n: a.ndim - len(self.dims) for n, a in self.arrays().items()}

    def load(self) -> dict[str, np.ndarray]:
        """The stored outputs as flat ``(N, ...)`` arrays (raw values, as computed); a
        :class:`StoreError` naming the damaged blocks if any."""
        done = self.present()
        missing = missing_files(self, done)
        if missing:  # then every damaged block, in one message
            raise damage_error(self, {**unreadable(self, done - set(missing)), **missing})
        try:
            with xr.open_zarr(
                self.path, mask_and_scale=False, decode_times=False, chunks=None, consolidated=True
            ) as ds:
                names = [v["name"] for v in self.config["dataset"]["variables"]]
                shape = {n: (self.n_points, *ds[n].shape[len(self.dims) :]) for n in ds.data_vars}
                return {n: np.asarray(ds[n].values).reshape(shape[n]) for n in names if n in shape}
        except Exception as e:  # a chunk that fails its checksum or cannot be decoded
            bad = unreadable(self, done)
            if bad:
                raise damage_error(self, bad) from e
            raise


def write_region(ds: xr.Dataset, path: Path, region: dict) -> None:
    """The one place block data reach the disk (tests patch it to simulate a full disk)."""
    ds.to_zarr(
        path, region=region, mode="r+", zarr_format=2, consolidated=False, write_empty_chunks=True
    )
