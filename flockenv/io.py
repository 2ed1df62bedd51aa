"""Crash-safe file output shared by every writer of the project (base layer).

* :func:`write_atomic` -- write bytes or text to a temporary file in the same folder,
  flush it to disk, then ``os.replace`` it into place: a reader (or a rerun after
  ``kill -9``) sees the old file or the new one, never a torn one.
* :func:`savez_atomic` -- the same for ``numpy.savez`` archives.
* :func:`json_safe` -- a plain-JSON copy of nested results (numpy scalars and arrays to
  Python, NaN/inf to ``None``), for strict ``json.dumps(..., allow_nan=False)``.
"""

from __future__ import annotations

import math
import os
import secrets
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np


def _temp_beside(path: Path, suffix: str) -> str:
    """Create an empty, uniquely named file beside ``path`` and return its name.

    Opened with mode ``0o666`` so that the umask applies (``tempfile.mkstemp`` would
    create it ``0o600``, and the rename would keep that mode for the final file).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.parent / f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}{suffix}"
        try:
            fd = os.open(tmp, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:  # pragma: no cover - a 32-bit name collision
            continue
        os.close(fd)
        return str(tmp)


def write_atomic(path: str | Path, data: bytes | str, fsync: bool = True) -> Path:
    """Replace ``path`` by ``data`` atomically (the folder is created if missing).

    Args:
        path: destination file.
        data: contents; ``str`` is written as UTF-8.
        fsync: flush the temporary file to disk before the rename (durable across a
            power loss, not only a process kill).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.
    """
    path = Path(path)
    raw = data.encode() if isinstance(data, str) else data
    tmp = _temp_beside(path, ".tmp")
    try:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def savez_atomic(path: str | Path, arrays: Mapping[str, Any]) -> Path:
    """``numpy.savez(path, **arrays)`` through a temporary file and an atomic rename."""
    path = Path(path)
    tmp = _temp_beside(path, ".tmp.npz")  # .npz suffix: savez would append one otherwise
    try:
        np.savez(tmp, **arrays)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def json_safe(obj: Any) -> Any:
    """Plain-JSON copy: mappings/sequences recursively, numpy to Python, NaN/inf to ``None``.

    Mapping keys become strings; numpy arrays become lists and numpy scalars Python
    numbers; objects whose ``box`` attribute is a tuple or list (size specs) become that
    box as a list; anything else is returned as is.
    """
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [json_safe(v) for v in obj.tolist()]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer | int):
        return int(obj)
    if isinstance(obj, np.floating | float):
        v = float(obj)  # also long doubles, whose tolist()/item() stay numpy scalars
        return v if math.isfinite(v) else None
    box = getattr(obj, "box", None)
    if isinstance(box, tuple | list):
        return list(box)
    return obj


__all__ = ["json_safe", "savez_atomic", "write_atomic"]
