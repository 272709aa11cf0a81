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

**Atomicity.** Every file is written under a temporary name in the same directory,
flushed to disk (``fsync``) and then renamed into place (``os.replace``; the manifest
with ``os.link``, which fails when another process created it first). A kill at any
moment leaves either the complete file or no file under the final name, so a store is
always either resumable or refused with a clear message.

**Configuration.** The manifest holds everything the results depend on: the grid axes
and fixed parameters, the protocol, the numerics, the chunk layout and the versions of
stickslip_jax, JAX and diffrax. A call whose configuration differs is refused with a
:class:`StoreError` naming what differs; nothing is overwritten. Every chunk file
carries the fingerprint (SHA-256 of the configuration) and its chunk index, start,
stop and parameter values, and is checked against them when it is read.

**Damage.** A chunk file that cannot be read (truncated or damaged by something other
than stickslip_jax) raises a :class:`StoreError` naming the file; it is never deleted
or overwritten automatically: delete it and call again to recompute that chunk. A
write that fails (full disk, read-only directory) raises an ``OSError`` with the
original ``errno`` and says how many chunks are safe; the partial temporary file is
removed.

**Several processes.** Chunk ``i`` belongs to process ``i % process_count``. Each
process computes its own chunks and then waits for the others' to appear; a call with
``process_count=1`` (the default) computes whatever is still missing, so it both
combines the pieces and repairs a store whose other processes died.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import hashlib
import json
import logging
import math
import os
import re
import secrets
import shutil
import socket
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import xarray as xr

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ChunkStore",
    "StoreError",
    "StoreIncompleteError",
    "StoreStatus",
    "combine_store",
    "store_status",
    "sweep_config",
]

logger = logging.getLogger("stickslip_jax")

#: Name and version of the store layout (part of the configuration).
FORMAT: str = "stickslip_jax chunk store"
FORMAT_VERSION: int = 1

MANIFEST = "manifest.json"
_CHUNK_RE = re.compile(r"^chunk-(\d+)\.nc$")
_TMP_RE = re.compile(r"^\.(?P<final>[^~]+)~(?P<host>[^~]*)~(?P<pid>\d+)~[0-9a-f]+\.tmp$")
_PER_OSCILLATOR_TRAILING = "oscillator"


class StoreError(ValueError):
    """A store that cannot be used as asked: another configuration, or a damaged file."""


class StoreIncompleteError(RuntimeError):
    """Chunks of a multi-process sweep are still missing from the store."""


# --------------------------------------------------------------------------------------
# Configuration and fingerprint


def _json_normal(obj):
    """``obj`` as it reads back from JSON (tuples -> lists, NumPy -> Python)."""
    return json.loads(json.dumps(obj, sort_keys=True, default=_json_default))


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {obj!r}")


def sweep_config(grid, protocol, numerics, dtype, chunk_size: int, function: str) -> dict:
    """Everything the stored results depend on, as JSON-normal data.

    ``grid`` is a :class:`~stickslip_jax._grid.Grid`, ``protocol`` and ``numerics`` the
    packed options of the sweep.
    """
    import diffrax
    import jax

    from . import __version__
    from ._indicators import STATE_COMPONENTS
    from ._options import numerics_config

    n_points = grid.size
    config = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "function": function,
        "versions": {
            "stickslip_jax": __version__,
            "jax": jax.__version__,
            "diffrax": diffrax.__version__,
        },
        "grid": {
            "axes": {k: np.asarray(v, np.float64).tolist() for k, v in grid.axes.items()},
            "axis_order": list(grid.axes),
            "scalars": {k: float(v) for k, v in grid.scalars.items()},
        },
        "protocol": {
            "y0": np.asarray(protocol.y0, np.float64).tolist(),
            "t_end": float(protocol.t_end),
            "t_transient": float(protocol.t_transient),
            "alpha": float(protocol.alpha),
            "delta": float(protocol.delta),
            "perturbation": float(protocol.perturbation),
        },
        "numerics": {
            **numerics_config(numerics, np.dtype(dtype)),
            "solver_repr": repr(numerics.solver),
            "regularisation_repr": repr(numerics.regularisation),
            "twin_components": [STATE_COMPONENTS[j] for j in numerics.twin_components],
        },
        "layout": {
            "n_points": int(n_points),
            "chunk_size": int(chunk_size),
            "n_chunks": math.ceil(n_points / chunk_size),
        },
    }
    return _json_normal(config)


def fingerprint(config: Mapping) -> str:
    """SHA-256 of the canonical JSON of ``config``."""
    text = json.dumps(config, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _flatten(d: Mapping, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _show(v) -> str:
    if v is _MISSING:
        return "(absent)"
    if isinstance(v, list) and len(v) > 4:
        return f"{len(v)} values {v[0]!r} .. {v[-1]!r}"
    return repr(v)


_MISSING = object()


def config_differences(stored: Mapping, current: Mapping) -> list[str]:
    """``"key: stored -> current"`` for every differing entry (dotted keys)."""
    a, b = _flatten(stored), _flatten(current)
    diffs = []
    for key in sorted(set(a) | set(b)):
        va, vb = a.get(key, _MISSING), b.get(key, _MISSING)
        if va != vb:
            diffs.append(f"{key}: {_show(va)} -> {_show(vb)}")
    return diffs


# --------------------------------------------------------------------------------------
# Atomic files


def _host() -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", socket.gethostname()) or "host"


def _create_tmp(directory: Path, final_name: str) -> Path:
    """A new, empty temporary file next to ``final_name`` (mode from the umask)."""
    name = f".{final_name}~{_host()}~{os.getpid()}~{secrets.token_hex(4)}.tmp"
    tmp = directory / name
    fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
    os.close(fd)
    return tmp


def _fsync_path(path: Path, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        if directory:  # not supported everywhere; the rename is still atomic
            return
        raise
    try:
        os.fsync(fd)
    except OSError:
        if not directory:
            raise
    finally:
        os.close(fd)


def _atomic_write(final: Path, write: Callable[[Path], None], *, exclusive: bool = False) -> bool:
    """Write ``final`` through a temporary file; ``False`` if ``exclusive`` and it exists."""
    tmp = _create_tmp(final.parent, final.name)
    try:
        write(tmp)
        _fsync_path(tmp)
        if exclusive:
            try:
                os.link(tmp, final)
            except FileExistsError:
                return False
            except OSError as e:  # no hard links on this file system
                if e.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV):
                    raise
                if final.exists():
                    return False
                os.replace(tmp, final)
        else:
            os.replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
    _fsync_path(final.parent, directory=True)
    return True


def _write_netcdf(ds: xr.Dataset, path: Path, encoding: dict) -> None:
    """The one place chunk data reach the disk (tests patch it to simulate a full disk)."""
    ds.to_netcdf(path, mode="w", format="NETCDF4", engine="netcdf4", encoding=encoding)


def _write_json(obj, path: Path) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=1, sort_keys=True)
        f.write("\n")


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


# --------------------------------------------------------------------------------------
# The store


class ChunkStore:
    """A store directory bound to one sweep configuration.

    Opening creates the directory and the manifest (unless ``writable=False``), or
    checks an existing manifest against ``config`` (a :class:`StoreError` naming the
    differences when they differ). A complete store can be read from a read-only
    directory.
    """

    def __init__(self, path: str | os.PathLike, config: Mapping, *, writable: bool = True):
        self.path = Path(path)
        self.config = dict(config)
        self.fingerprint = fingerprint(self.config)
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
                n for n in os.listdir(path) if not _TMP_RE.match(n) and not n.startswith(".nfs")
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
            _atomic_write(
                self.path / MANIFEST, lambda tmp: _write_json(content, tmp), exclusive=True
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
        if stored != self.config:
            diffs = config_differences(stored, self.config)
            hint = ""
            if any(d.startswith("layout.chunk_size") for d in diffs):
                hint = (
                    f" To resume this store pass chunk_size="
                    f"{stored.get('layout', {}).get('chunk_size')}."
                )
            shown = "; ".join(diffs[:8]) + ("; ..." if len(diffs) > 8 else "")
            raise StoreError(
                f"store {str(self.path)!r} was written by a different configuration "
                f"(stored -> this call: {shown}). Refusing to mix or overwrite it; use "
                f"another `store` path, or delete this one to start over.{hint}"
            )
        if content.get("fingerprint") != self.fingerprint:
            raise StoreError(
                f"the manifest of store {str(self.path)!r} has a wrong fingerprint "
                "(edited or damaged); refusing to use it."
            )

    def _remove_stale_tmp(self) -> None:
        host = _host()
        for name in os.listdir(self.path):
            m = _TMP_RE.match(name)
            if m and m["host"] == host and not _pid_alive(int(m["pid"])):
                with contextlib.suppress(OSError):
                    os.unlink(self.path / name)

    def _probe_writable(self) -> None:
        try:
            tmp = _create_tmp(self.path, "probe")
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
            if m:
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
            _atomic_write(final, lambda tmp: _write_netcdf(ds, tmp, encoding))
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
                _PER_OSCILLATOR_TRAILING if (j == 1 and size == 2) else f"{name}_dim{j}"
                for j, size in enumerate(arr.shape[1:], start=1)
            )
            data_vars[name] = (("point", *trailing), arr)
        coords = {"point": ("point", np.arange(start, stop, dtype=np.int64))}
        for name in self.config["grid"]["axis_order"]:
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

    def _damaged(self, path: Path, why: str) -> StoreError:
        return StoreError(
            f"chunk file {str(path)!r} is unusable: {why}. Chunk files are written "
            "atomically, so it was truncated or damaged outside stickslip_jax. Nothing was "
            "deleted; delete this file and call again to recompute its chunk."
        )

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
            for name in self.config["grid"]["axis_order"]:
                if name not in ds.coords or not np.array_equal(
                    ds[name].values, np.asarray(points[name], np.float64)
                ):
                    raise self._damaged(path, f"its {name!r} values are not the grid's")
        axes = set(self.config["grid"]["axis_order"])
        outputs = {n: np.asarray(ds[n].values) for n in ds.data_vars if n not in axes}
        return outputs, attrs


# --------------------------------------------------------------------------------------
# Inspecting and combining


@dataclass(frozen=True)
class StoreStatus:
    """What a store holds.

    - ``path``: the store directory.
    - ``config``: the configuration of the sweep (from the manifest).
    - ``n_points``, ``chunk_size``, ``n_chunks``: its layout.
    - ``done``, ``missing``: chunk indices present / still to compute.
    - ``points_done``: points in the present chunks.
    - ``status_counts``: points per status over the present chunks.
    """

    path: Path
    config: dict
    n_points: int
    chunk_size: int
    n_chunks: int
    done: tuple[int, ...]
    missing: tuple[int, ...]
    points_done: int
    status_counts: dict[str, int]

    @property
    def complete(self) -> bool:
        return not self.missing


def store_status(path: str | os.PathLike) -> StoreStatus:
    """Inspect the store at ``path`` without computing or changing anything.

    Raises a :class:`StoreError` when it is not a store or a chunk file is damaged.
    """
    from ._indicators import STATUS_MEANINGS

    content = ChunkStore.read_manifest(Path(path))
    store = ChunkStore(path, content["config"], writable=False)
    done = sorted(store.present())
    counts = dict.fromkeys(STATUS_MEANINGS, 0)
    points_done = 0
    for i in done:
        outputs, _ = store.load(i)
        start, stop = store.bounds(i)
        points_done += stop - start
        if "status" in outputs:
            for code, c in enumerate(np.bincount(outputs["status"], minlength=len(counts))):
                counts[STATUS_MEANINGS[code]] += int(c)
    return StoreStatus(
        path=store.path,
        config=store.config,
        n_points=store.n_points,
        chunk_size=store.chunk_size,
        n_chunks=store.n_chunks,
        done=tuple(done),
        missing=tuple(i for i in range(store.n_chunks) if i not in set(done)),
        points_done=points_done,
        status_counts=counts,
    )


def _classify_grid_arguments(config: Mapping) -> dict:
    """The ``classify_grid`` keyword arguments that reproduce ``config``."""
    import diffrax

    from ._model import Regularisation

    grid, prot, num = config["grid"], config["protocol"], config["numerics"]
    kwargs: dict[str, object] = {}
    for name in grid["axis_order"]:
        kwargs[name] = np.asarray(grid["axes"][name], np.float64)
    kwargs.update(grid["scalars"])
    kwargs.update(prot)
    solver_cls = getattr(diffrax, num["solver"], None)
    solver = solver_cls() if solver_cls is not None else None
    if solver is None or repr(solver) != num["solver_repr"]:
        raise StoreError(
            f"cannot rebuild the solver {num['solver_repr']} of this store; call "
            "classify_grid with the original arguments and `store=` instead."
        )
    regularisation = Regularisation(band=num["regularisation_band"])
    if repr(regularisation) != num["regularisation_repr"]:
        raise StoreError(
            f"cannot rebuild the regularisation {num['regularisation_repr']} of this store; "
            "call classify_grid with the original arguments and `store=` instead."
        )
    kwargs.update(
        solver=solver,
        rtol=num["rtol"],
        atol=num["atol"],
        max_steps=int(num["max_steps"]),
        regularisation=regularisation,
        escape_radius=num["escape_radius"],
        twin_components=tuple(num["twin_components"]),
        dtype=num["dtype"],
        chunk_size=int(config["layout"]["chunk_size"]),
    )
    return kwargs


def combine_store(path: str | os.PathLike, *, progress: bool = False) -> xr.Dataset:
    """The Dataset of a complete store, without the original arguments.

    Rebuilds the ``classify_grid`` call from the store's manifest and assembles the
    stored chunks; nothing is computed. Raises a :class:`StoreIncompleteError` naming
    the missing chunks when the sweep is not finished (a ``classify_grid`` call with
    the same arguments and ``store=path`` computes them), and a :class:`StoreError`
    when the store was written by another stickslip_jax version.
    """
    from . import __version__
    from ._classify import classify_grid

    content = ChunkStore.read_manifest(Path(path))
    config = content["config"]
    if config.get("function") != "classify_grid":
        raise StoreError(f"store {str(path)!r} was not written by classify_grid.")
    stored_version = config.get("versions", {}).get("stickslip_jax")
    if stored_version != __version__:
        raise StoreError(
            f"store {str(path)!r} was written by stickslip_jax {stored_version}, this is "
            f"{__version__}; it cannot be combined by this version."
        )
    store = ChunkStore(path, config, writable=False)
    missing = sorted(set(range(store.n_chunks)) - store.present())
    if missing:
        shown = ", ".join(map(str, missing[:20])) + (", ..." if len(missing) > 20 else "")
        raise StoreIncompleteError(
            f"store {str(path)!r} is missing {len(missing)} of {store.n_chunks} chunks "
            f"({shown}). Let the processes that own them finish, or compute them with "
            "classify_grid(<same arguments>, store=path)."
        )
    return classify_grid(**_classify_grid_arguments(config), store=path, progress=progress)
