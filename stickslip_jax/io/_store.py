"""Stores: a sweep streamed to disk chunk by chunk, resumable after a kill.

A store is a directory::

    PATH/manifest.json        the sweep's configuration and its fingerprint (JSON),
                              written once, never modified
    PATH/chunk-000000.nc      one netCDF-4 file per finished chunk (flat ``point``
    PATH/chunk-000001.nc      dimension, the raw outputs of the chunk, the swept
    ...                       parameter values, the fingerprint in the attributes)
    PATH/.chunk-000002.nc~HOST~PID~RANDOM.tmp
                              a write in progress (left behind by a killed process;
                              removed by the next call on the same host)

Every file is written atomically (``_files.py``), so a store is always either
resumable or refused with a clear message.

**Configuration.** The manifest holds everything the results depend on: the system
(class, structure, fixed data), the grid axes and fixed parameters, the protocol, the
numerics (with the step checks that apply to the system, ``numerics.step_checks``),
the indicators, the chunk layout, the versions of stickslip_jax, JAX and
diffrax, how the results were computed (``compute``: the backend and, on CPUs, XLA's
loop-kernel threshold and vector width; ``_setup.compute_settings``; a store written
before it was recorded resumes without it), and what the Dataset is built from. A call
whose configuration differs is refused with a :class:`StoreError` naming what differs;
nothing is overwritten. Every
chunk file carries the fingerprint (SHA-256 of the configuration) and its chunk index,
start, stop and parameter values, and is checked against them when it is read.

**Damage.** A chunk file that cannot be read raises a :class:`StoreError` naming the
file (all of them, where all are read; ``store_status`` lists them); it is never used,
deleted or overwritten automatically: delete it and call again to recompute that
chunk. A write that fails (full disk, read-only directory) raises an ``OSError`` with
the original ``errno`` and says how many chunks are safe; the partial temporary file
is removed.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import json
import os
import re
import shutil
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import xarray as xr

from . import _files
from ._layout import per_point_names

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ChunkStore",
    "StoreDamageError",
    "StoreError",
    "StoreIncompleteError",
    "config_refusal",
]

#: Name and version of the store layout (part of the configuration).
FORMAT: str = "stickslip_jax chunk store"
FORMAT_VERSION: int = 2

MANIFEST = "manifest.json"
_CHUNK_RE = re.compile(r"^chunk-(\d+)\.nc$")


class StoreError(ValueError):
    """A store that cannot be used as asked: another configuration, or a damaged file."""


class StoreIncompleteError(RuntimeError):
    """Chunks of a multi-process sweep are still missing from the store."""


class StoreDamageError(StoreError):
    """Files of a store damaged outside stickslip_jax: never used, deleted or
    overwritten. ``delete_to_repair``: the files to delete so that the same call
    recomputes what they held; ``why``: what is wrong (one file)."""

    def __init__(self, message: str, delete_to_repair, why: str = ""):
        super().__init__(message)
        self.delete_to_repair = tuple(Path(p) for p in delete_to_repair)
        self.why = why


def config_refusal(path, stored: Mapping, config: Mapping) -> StoreError:
    """The :class:`StoreError` refusing store ``path`` of configuration ``stored`` for a
    call of configuration ``config``: what differs (stored -> this call)."""
    diffs = _files.config_differences(stored, config)
    # What the Dataset is built from follows from the rest: list it last.
    diffs.sort(key=lambda d: d.startswith("dataset."))
    hint = ""
    if any(d.startswith("layout.chunk_size") for d in diffs):
        hint = (
            f" To resume this store pass chunk_size={stored.get('layout', {}).get('chunk_size')}."
        )
    elif any(d.startswith("compute.xla_cpu") for d in diffs):
        hint = (
            " To resume it compute as it was: import stickslip_jax before JAX starts, or set"
            " STICKSLIP_JAX_LOOP_KERNELS / STICKSLIP_JAX_VECTOR_WIDTH as its writer had them."
        )
    shown = "; ".join(diffs[:8]) + ("; ..." if len(diffs) > 8 else "")
    return StoreError(
        f"store {str(path)!r} was written by a different configuration "
        f"(stored -> this call: {shown}). Refusing to mix or overwrite it; use "
        f"another `store` path, or delete this one to start over.{hint}"
    )


class ChunkStore:
    """A store directory bound to one sweep configuration.

    Opening creates the directory and the manifest (unless ``writable=False``), or
    checks an existing manifest against ``config`` (a :class:`StoreError` naming the
    differences when they differ). A complete store can be read from a read-only
    directory.
    """

    def __init__(self, path: str | os.PathLike, config: Mapping, *, writable: bool = True):
        self.path = Path(path)
        self.n_oscillators = int(config["system"]["n"])
        self.config = dict(config)
        self.fingerprint = _files.fingerprint(self.config)
        layout = self.config["layout"]
        self.n_points = int(layout["n_points"])
        self.chunk_size = int(layout["chunk_size"])
        self.n_chunks = int(layout["n_chunks"])
        self._width = max(6, len(str(self.n_chunks - 1)))
        self._open(writable)

    # -- opening ----------------------------------------------------------------------

    def _open(self, writable: bool) -> None:
        path = self.path
        if path.exists() and not path.is_dir():
            raise StoreError(f"store path {str(path)!r} exists and is not a directory.")
        if writable:
            try:
                path.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise self._write_failure(f"the store directory {str(path)!r}", e) from e
        elif not path.is_dir():
            raise StoreError(f"no store at {str(path)!r}.")
        manifest = path / MANIFEST
        if not manifest.exists():
            others = [
                n
                for n in os.listdir(path)
                if not _files.TMP_RE.match(n) and not n.startswith(".nfs")
            ]
            if others:
                chunks = [n for n in others if _CHUNK_RE.match(n)]
                what = (
                    "holds chunk files but no manifest.json (damaged store)"
                    if chunks
                    else "is not empty and is not a stickslip_jax store (no manifest.json)"
                )
                raise StoreError(
                    f"directory {str(path)!r} {what}; refusing to write into it. "
                    "Give a new or empty directory as `store`."
                )
            if not writable:
                raise StoreError(f"no store at {str(path)!r} (no manifest.json).")
            self._create_manifest()
        self._check_manifest()

    def prepare_writes(self) -> None:
        """Before computing: remove temporary files of dead processes on this host and
        check that the directory is writable (a read-only store fails before any work)."""
        self._remove_stale_tmp()
        self._probe_writable()

    def _manifest_content(self) -> dict:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "fingerprint": self.fingerprint,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "config": self.config,
        }

    def _create_manifest(self) -> None:
        content = self._manifest_content()
        try:
            _files.atomic_write(
                self.path / MANIFEST, lambda tmp: _files.write_json(content, tmp), exclusive=True
            )
        except OSError as e:
            raise self._write_failure("the manifest", e) from e

    @staticmethod
    def read_manifest(path: Path) -> dict:
        manifest = Path(path) / MANIFEST
        try:
            with open(manifest, encoding="utf-8") as f:
                content = json.load(f)
        except FileNotFoundError:
            raise StoreError(f"no store at {str(path)!r} (no {MANIFEST}).") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise StoreError(
                f"the manifest {str(manifest)!r} of the store is unreadable ({e}); it was "
                "damaged outside stickslip_jax (it is written atomically). Nothing was "
                "changed; restore it or start a new store."
            ) from e
        if not (
            isinstance(content, dict)
            and content.get("format") == FORMAT
            and isinstance(content.get("config"), dict)
        ):
            raise StoreError(f"{str(manifest)!r} is not the manifest of a stickslip_jax store.")
        return content

    def _check_manifest(self) -> None:
        content = self.read_manifest(self.path)
        stored = content["config"]
        self.config = _files.as_recorded(stored, self.config)
        self.fingerprint = _files.fingerprint(self.config)
        if stored != self.config:
            raise config_refusal(self.path, stored, self.config)
        if content.get("fingerprint") != self.fingerprint:
            raise StoreError(
                f"the manifest of store {str(self.path)!r} has a wrong fingerprint "
                "(edited or damaged); refusing to use it."
            )

    def _remove_stale_tmp(self) -> None:
        host = _files.host()
        for name in os.listdir(self.path):
            m = _files.TMP_RE.match(name)
            if m and m["host"] == host and not _files.pid_alive(int(m["pid"])):
                with contextlib.suppress(OSError):
                    os.unlink(self.path / name)

    def _probe_writable(self) -> None:
        try:
            tmp = _files.create_tmp(self.path, "probe")
        except OSError as e:
            raise self._write_failure("to the store", e) from e
        with contextlib.suppress(OSError):
            os.unlink(tmp)

    def _write_failure(self, what: str, e: BaseException) -> OSError:
        code = e.errno if isinstance(e, OSError) and e.errno else None
        try:
            free = shutil.disk_usage(self.path if self.path.is_dir() else self.path.parent).free
        except OSError:
            free = None
        if code is None:  # netCDF/HDF5 errors carry no errno
            code = errno.ENOSPC if free is not None and free < 64 * 2**20 else errno.EIO
        if code == errno.ENOSPC:
            advice = "free some disk space"
        elif code in (errno.EACCES, errno.EPERM, errno.EROFS):
            advice = "make the directory writable (or copy the store somewhere writable)"
        else:
            advice = "fix the cause"
        try:
            n_safe = len(self.present()) if self.path.is_dir() else 0
        except OSError:
            n_safe = 0
        space = f" ({free} bytes free there)" if free is not None else ""
        return OSError(
            code,
            f"cannot write {what} in store {str(self.path)!r}: {e}{space}. The {n_safe} "
            f"chunk file(s) already in the store are intact; {advice}, then call again "
            "with the same arguments to resume.",
        )

    # -- chunks -----------------------------------------------------------------------

    def bounds(self, index: int) -> tuple[int, int]:
        start = index * self.chunk_size
        return start, min(start + self.chunk_size, self.n_points)

    def chunk_path(self, index: int) -> Path:
        return self.path / f"chunk-{index:0{self._width}d}.nc"

    def present(self) -> set[int]:
        """Indices of the chunk files in the store."""
        found = set()
        for name in os.listdir(self.path):
            m = _CHUNK_RE.match(name)
            if m and name == self.chunk_path(int(m[1])).name:  # not a stray "chunk-1.nc"
                found.add(int(m[1]))
        return {i for i in found if i < self.n_chunks}

    def has(self, index: int) -> bool:
        return self.chunk_path(index).exists()

    def write(
        self,
        index: int,
        outputs: Mapping[str, np.ndarray],
        points: Mapping[str, np.ndarray],
        *,
        process_index: int = 0,
        status_counts: Mapping[str, int] | None = None,
    ) -> Path:
        """Store chunk ``index`` (``outputs`` and ``points`` cut to the chunk)."""
        start, stop = self.bounds(index)
        ds = self._chunk_dataset(index, start, stop, outputs, points, process_index, status_counts)
        encoding = {name: {"_FillValue": None} for name in (*ds.data_vars, *ds.coords)}
        final = self.chunk_path(index)
        try:
            _files.atomic_write(final, lambda tmp: _files.write_netcdf(ds, tmp, encoding))
        except (OSError, RuntimeError) as e:
            raise self._write_failure(f"chunk {index} ({final.name})", e) from e
        return final

    def _chunk_dataset(self, index, start, stop, outputs, points, process_index, counts):
        n = stop - start
        data_vars = {}
        for name, arr in outputs.items():
            arr = np.asarray(arr)
            if arr.shape[:1] != (n,):
                raise ValueError(f"output {name!r} of chunk {index} has shape {arr.shape}")
            trailing = tuple(
                "oscillator" if (j == 1 and size == self.n_oscillators) else f"{name}_dim{j}"
                for j, size in enumerate(arr.shape[1:], start=1)
            )
            data_vars[name] = (("point", *trailing), arr)
        coords = {"point": ("point", np.arange(start, stop, dtype=np.int64))}
        for name in per_point_names(self.config["grid"]):
            coords[name] = ("point", np.asarray(points[name], np.float64))
        attrs = {
            "title": "stickslip_jax store chunk",
            "stickslip_jax_store_format": f"{FORMAT} {FORMAT_VERSION}",
            "stickslip_jax_store_fingerprint": self.fingerprint,
            "chunk_index": int(index),
            "n_chunks": int(self.n_chunks),
            "start": int(start),
            "stop": int(stop),
            "process_index": int(process_index),
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        }
        if counts is not None:
            attrs["status_counts_json"] = json.dumps(dict(counts))
        return xr.Dataset(data_vars, coords=coords, attrs=attrs)

    def _damaged(self, path: Path, why: str) -> StoreDamageError:
        return StoreDamageError(
            f"chunk file {str(path)!r} is unusable: {why}. Chunk files are written "
            "atomically, so it was truncated or damaged outside stickslip_jax. Nothing was "
            "deleted; delete this file and call again to recompute its chunk.",
            [path],
            why,
        )

    def load_each(self, indices, put, points=None) -> None:
        """``put(index, outputs)`` for each good chunk of ``indices`` (``points(i)``: its
        parameter values, checked), then one StoreError naming every damaged file."""
        bad: list[StoreDamageError] = []
        for i in indices:
            try:
                put(i, self.load(i, None if points is None else points(i))[0])
            except StoreDamageError as e:
                bad.append(e)
        if len(bad) > 1:
            files = [e.delete_to_repair[0] for e in bad]
            shown = "; ".join(f"{str(e.delete_to_repair[0])!r} ({e.why})" for e in bad[:10])
            raise StoreDamageError(
                f"{len(bad)} chunk files of store {str(self.path)!r} are unusable: {shown}"
                f"{'; ...' if len(bad) > 10 else ''}. Chunk files are written atomically, "
                "so they were damaged outside stickslip_jax. Nothing was deleted; delete "
                "these files (all of them in this error's `delete_to_repair`) and call "
                "again to recompute their chunks.",
                files,
            ) from bad[0]
        if bad:
            raise bad[0]

    def load(
        self, index: int, points: Mapping[str, np.ndarray] | None = None
    ) -> tuple[dict[str, np.ndarray], dict]:
        """The outputs and attributes of chunk ``index``, checked against the store.

        ``points``, if given, are the swept parameter values of the chunk's points.
        """
        path = self.chunk_path(index)
        start, stop = self.bounds(index)
        try:
            with xr.open_dataset(
                path,
                engine="netcdf4",
                mask_and_scale=False,
                decode_times=False,
                decode_timedelta=False,
                cache=False,
            ) as ds:
                ds = ds.load()
        except FileNotFoundError:
            raise
        except Exception as e:  # netCDF4/HDF5 raise OSError, RuntimeError, KeyError...
            raise self._damaged(path, f"it cannot be read ({type(e).__name__}: {e})") from e
        attrs = dict(ds.attrs)
        if attrs.get("stickslip_jax_store_fingerprint") != self.fingerprint:
            raise self._damaged(path, "its fingerprint is not the store's")
        for key, want in (("chunk_index", index), ("start", start), ("stop", stop)):
            if int(attrs.get(key, -1)) != want:
                raise self._damaged(path, f"its {key} is {attrs.get(key)!r}, expected {want}")
        n = stop - start
        if "point" not in ds.coords or ds.sizes.get("point") != n:
            raise self._damaged(path, f"it does not hold {n} points")
        if not np.array_equal(ds["point"].values, np.arange(start, stop)):
            raise self._damaged(path, "its point indices are wrong")
        if points is not None:
            for name in per_point_names(self.config["grid"]):
                if name not in ds.coords or not np.array_equal(
                    ds[name].values, np.asarray(points[name], np.float64)
                ):
                    raise self._damaged(path, f"its {name!r} values are not the grid's")
        recorded = set(per_point_names(self.config["grid"]))
        outputs = {n: np.asarray(ds[n].values) for n in ds.data_vars if n not in recorded}
        return outputs, attrs
