"""Files of a store: the configuration fingerprint and atomic writes.

**Atomicity.** Every file is written under a temporary name in the same directory,
flushed to disk (``fsync``) and then renamed into place (``os.replace``; the manifest
with ``os.link``, which fails when another process created it first). A kill at any
moment leaves either the complete file or no file under the final name. Temporary
files are named ``.FINAL~HOST~PID~RANDOM.tmp``, so that the next call on the same host
can remove those of dead processes.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import os
import re
import secrets
import socket
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import xarray as xr

__all__ = [
    "LATER_SECTIONS",
    "TMP_RE",
    "as_recorded",
    "atomic_write",
    "config_differences",
    "create_tmp",
    "fingerprint",
    "host",
    "json_normal",
    "pid_alive",
    "write_json",
    "write_netcdf",
]

TMP_RE = re.compile(r"^\.(?P<final>[^~]+)~(?P<host>[^~]*)~(?P<pid>\d+)~[0-9a-f]+\.tmp$")


def json_normal(obj):
    """``obj`` as it reads back from JSON (tuples -> lists, NumPy -> Python)."""
    return json.loads(json.dumps(obj, sort_keys=True, default=_json_default))


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON serialisable: {obj!r}")


#: Sections of a store's configuration that stores written by earlier versions of the
#: package lack (``compute``: the backend and XLA settings, since 2026-12-25).
LATER_SECTIONS: tuple[str, ...] = ("compute",)


def as_recorded(stored: Mapping, config: Mapping) -> dict:
    """``config`` without the :data:`LATER_SECTIONS` that the ``stored`` configuration
    lacks, so that a store written before they were recorded still resumes."""
    return {k: v for k, v in config.items() if k in stored or k not in LATER_SECTIONS}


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
            diffs.append(f"{key}: {_show(va)} -> {_show(vb)}{_first_difference(va, vb)}")
    return diffs


def _first_difference(va, vb) -> str:
    """Where two long lists of one length differ (their summaries read the same)."""
    if not (isinstance(va, list) and isinstance(vb, list) and len(va) == len(vb) > 4):
        return ""
    k = next((i for i, (x, y) in enumerate(zip(va, vb, strict=True)) if x != y), None)
    if k is None:
        return ""
    return f" (first difference at index {k}: {_show(va[k])} -> {_show(vb[k])})"


def host() -> str:
    return re.sub(r"[^A-Za-z0-9_.-]", "_", socket.gethostname()) or "host"


def create_tmp(directory: Path, final_name: str) -> Path:
    """A new, empty temporary file next to ``final_name`` (mode from the umask)."""
    name = f".{final_name}~{host()}~{os.getpid()}~{secrets.token_hex(4)}.tmp"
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


def atomic_write(final: Path, write: Callable[[Path], None], *, exclusive: bool = False) -> bool:
    """Write ``final`` through a temporary file; ``False`` if ``exclusive`` and it exists."""
    tmp = create_tmp(final.parent, final.name)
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


def write_netcdf(ds: xr.Dataset, path: Path, encoding: dict) -> None:
    """The one place chunk data reach the disk (tests patch it to simulate a full disk)."""
    ds.to_netcdf(path, mode="w", format="NETCDF4", engine="netcdf4", encoding=encoding)


def write_json(obj, path: Path) -> None:
    with open(path, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=1, sort_keys=True)
        f.write("\n")


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
