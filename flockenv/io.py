"""Crash-safe file output shared by every writer of the project (base layer).

* :func:`write_atomic` -- write bytes or text to a temporary file in the same folder,
  flush it to disk, then ``os.replace`` it into place: a reader (or a rerun after
  ``kill -9``) sees the old file or the new one, never a torn one.
* :func:`savez_atomic` -- the same for ``numpy.savez`` archives;
  :func:`remove_stale_temps` deletes the temporary files a killed writer left.
* :func:`json_safe` -- a plain-JSON copy of nested results (numpy scalars and arrays to
  Python, NaN/inf to ``None``), for strict ``json.dumps(..., allow_nan=False)``.
* :func:`check_writable_file`, :func:`check_writable_dir`, :func:`check_readable_file` --
  refuse an output (or input) path before any computation, with a
  :class:`~flockenv.config.ConfigError` that names the path and what it is for.
* :func:`progress_enabled` -- whether a progress bar should be drawn (not into logs).
"""

from __future__ import annotations

import math
import os
import secrets
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from flockenv.config import ConfigError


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


def remove_stale_temps(path: str | Path) -> int:
    """Delete the temporary files that killed writers of ``path`` left beside it.

    :func:`write_atomic` and :func:`savez_atomic` write ``.<name>.<pid>.<hex>.tmp*`` and
    remove it themselves, unless the process is killed (``kill -9``) between creating it
    and the rename. Call this once nothing writes ``path`` any more (e.g. when a run has
    finished and its checkpoint is deleted), so an interrupted run leaves nothing behind.

    Returns:
        Number of files removed.
    """
    path = Path(path)
    n = 0
    for tmp in path.parent.glob(f".{path.name}.*.tmp*"):
        tmp.unlink(missing_ok=True)
        n += 1
    return n


def save_figure(fig: Any, path: str | Path, dpi: int = 110) -> Path:
    """Render a matplotlib figure to PNG, write it atomically to ``path``, close the figure.

    Rendering to memory first means a crash mid-render leaves the old file whole.
    """
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return write_atomic(path, buf.getvalue(), fsync=False)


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


def _nearest_existing(path: Path) -> Path:
    """``path`` itself if it exists, else its closest existing ancestor."""
    p = path.absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def _check_creatable(path: Path, what: str) -> None:
    """The folders above ``path`` exist or can be created, and the last one is writable."""
    anchor = _nearest_existing(path.parent)
    if not anchor.is_dir():
        raise ConfigError(
            f"{what}: cannot create {path}: {anchor} is a file, not a folder; choose another path"
        )
    if not os.access(anchor, os.W_OK | os.X_OK):
        raise ConfigError(
            f"{what}: cannot write {path}: folder {anchor} is not writable; choose another path"
        )


def check_writable_file(path: str | Path, what: str) -> Path:
    """Check, before any computation, that a file can be written at ``path``.

    The path must not be an existing folder, and its nearest existing parent must be a
    writable folder (missing folders in between are created by the writers). Nothing
    is created.

    Args:
        path: the output file.
        what: what it is for, in the message (``"run.output"``, ``"--out (the report)"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigError: the message names ``what``, the path and the problem.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{what}: {path} is a folder; give the path of a file")
    _check_creatable(path, what)
    return path


def check_writable_dir(path: str | Path, what: str) -> Path:
    """Check, before any computation, that files can be written in the folder ``path``.

    The path must not be an existing file; it must be a writable folder, or its nearest
    existing parent must be one (it can then be created). Nothing is created.

    Args:
        path: the output folder.
        what: what it is for, in the message (``"--out (figures and tables)"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigError: the message names ``what``, the path and the problem.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{what}: {path} is a file; give the path of a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise ConfigError(f"{what}: folder {path} is not writable; choose another path")
        return path
    _check_creatable(path, what)
    return path


def check_readable_file(path: str | Path, what: str) -> Path:
    """Check that an input file exists, is a file and can be read.

    Args:
        path: the input file.
        what: what it is for, in the message (``"sim.init_file"``).

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ConfigError: the message names ``what``, the path and the problem.
    """
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{what}: {path} does not exist")
    if path.is_dir():
        raise ConfigError(f"{what}: {path} is a folder; give the path of a file")
    if not os.access(path, os.R_OK):
        raise ConfigError(f"{what}: {path} is not readable")
    return path


def progress_enabled(requested: bool) -> bool:
    """Whether to draw a progress bar that was ``requested`` (e.g. ``not --quiet``).

    Bars are drawn only where someone watches them: when stderr is a terminal (or in
    a Jupyter kernel). Redirected to a file or a pipe, a bar writes a carriage-return
    line per update (a log of tens of KB), so it is off there unless the environment
    variable ``FLOCKENV_PROGRESS=1`` forces it on; ``FLOCKENV_PROGRESS=0`` turns every
    bar off.

    Args:
        requested: the caller's wish (``False`` always gives ``False``).

    Returns:
        ``True`` to draw the bar.
    """
    if not requested:
        return False
    forced = os.environ.get("FLOCKENV_PROGRESS", "").strip()
    if forced in ("0", "1"):
        return forced == "1"
    if "ipykernel" in sys.modules:
        return True
    stream = sys.stderr
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


__all__ = [
    "save_figure",
    "check_readable_file",
    "check_writable_dir",
    "check_writable_file",
    "json_safe",
    "progress_enabled",
    "savez_atomic",
    "write_atomic",
]
