"""What flockenv keeps on disk between runs, and ``flockenv cache [clear [--stale]]``.

Two caches live outside a checkout:

* **snapshots**: the env's warm-start states (:mod:`flockenv.env.snapshots`), one
  ``<key>.npz`` each under :func:`snapshot_dir`. The key is a digest of the physics
  config, the thermalisation length, the seed and the code that computes a snapshot
  (:func:`flockenv.provenance.code_key` ``("snapshot")``: the sources of the engine and
  of the snapshot module, and the numba / numpy versions), so a snapshot computed by
  other code is never read: its name differs, and each file also records the key it
  was made under (``meta``), which a read checks.
* **kernels**: numba's compiled kernels of the package (``cache=True``), in the folder
  numba picks for each source folder (``NUMBA_CACHE_DIR``, ``__pycache__`` beside the
  sources, or the user-wide cache). They are purged at import when any kernel source
  changed (:mod:`flockenv._jit_cache`).

Where: ``$FLOCKENV_CACHE`` if set, else ``$XDG_CACHE_HOME/flockenv``, else
``~/.cache/flockenv``; snapshots go in its ``snapshots/`` folder. A snapshot is
*stale* when the present code would not produce it (it was written by another version
of the engine, or before files recorded their key); stale files are never served, only
listed here until cleared.

Results that you name (``flockenv simulate`` outputs, sweep and frontier stores) are not
caches and are not listed: each records the code key of what computed it, and a rerun
recomputes an entry computed by other code instead of serving it.

Command line::

    flockenv cache              # list: where, how many entries, how much, how many stale
    flockenv cache clear        # remove every cached snapshot and compiled kernel
    flockenv cache clear --stale  # remove only what the present code would not produce

Base layer: reads files only (the standard library and numpy).
"""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

#: The ``meta`` entry that a snapshot file records its key's inputs in.
META_KEY = "meta"


def cache_root() -> Path:
    """``$FLOCKENV_CACHE``, else ``$XDG_CACHE_HOME/flockenv``, else ``~/.cache/flockenv``."""
    env = os.environ.get("FLOCKENV_CACHE")
    if env:
        return Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "flockenv"


def snapshot_dir() -> Path:
    """The default folder of the warm-start snapshots: ``cache_root() / "snapshots"``."""
    return cache_root() / "snapshots"


@dataclass
class CacheListing:
    """One cache: where it is and what it holds.

    Attributes:
        kind: ``"snapshots"`` or ``"kernels"``.
        where: its folders.
        files: every entry (cache file).
        stale: the entries the present code would not produce.
        size: bytes of all entries.
    """

    kind: str
    where: list[Path]
    files: list[Path] = field(default_factory=list)
    stale: list[Path] = field(default_factory=list)
    size: int = 0


def snapshot_is_current(path: Path, current_code: str | None = None) -> bool:
    """Whether the snapshot file ``path`` was written by the present code.

    Args:
        path: a ``<key>.npz`` snapshot.
        current_code: the present ``code_key("snapshot")`` (computed if ``None``).

    Returns:
        ``True`` if its ``meta`` records the present snapshot code key and its file name
        is the key it records; ``False`` for anything else (no ``meta``: written before
        snapshots recorded their key; unreadable; other code).
    """
    import numpy as np

    from flockenv.provenance import code_key

    code = current_code or code_key("snapshot")
    try:
        with np.load(path) as data:
            meta = json.loads(str(data[META_KEY]))
    except Exception:  # noqa: BLE001 - damaged, foreign or old: not current
        return False
    return meta.get("code") == code and meta.get("key") == path.stem


def list_snapshots(folder: Path | None = None) -> CacheListing:
    """The snapshot cache: files, stale files, total size."""
    from flockenv.provenance import code_key

    legacy = folder is None  # the default: also the files of the old layout
    folder = Path(folder) if folder is not None else snapshot_dir()
    out = CacheListing("snapshots", [folder])
    code = code_key("snapshot")
    paths = sorted(folder.glob("*.npz")) if folder.is_dir() else []
    if legacy and cache_root().is_dir():
        # Before snapshots had their own folder, $FLOCKENV_CACHE itself held them: such
        # files are never read now (other code wrote them), listed as stale to clear.
        paths += sorted(cache_root().glob("*.npz"))
    for path in paths:
        if ".tmp" in path.name:  # a writer's temporary file (or one a kill left)
            continue
        out.files.append(path)
        out.size += path.stat().st_size
        if not snapshot_is_current(path, code):
            out.stale.append(path)
    return out


def list_kernels() -> CacheListing:
    """Numba's cached kernels of the package's kernel modules (stale: none after import)."""
    from flockenv._jit_cache import kernel_cache_files

    by_folder = kernel_cache_files()
    out = CacheListing("kernels", sorted(by_folder))
    for _, (files, current) in sorted(by_folder.items()):
        for path in files:
            out.files.append(path)
            out.size += path.stat().st_size
            if not current:
                out.stale.append(path)
    out.files.sort()
    return out


def listings() -> list[CacheListing]:
    """Every cache flockenv writes outside a checkout."""
    return [list_snapshots(), list_kernels()]


def clear(stale_only: bool = False, kinds: Sequence[str] = ("snapshots", "kernels")) -> int:
    """Delete cached entries.

    Args:
        stale_only: only what the present code would not produce.
        kinds: which caches.

    Returns:
        The number of files removed.
    """
    n = 0
    for listing in listings():
        if listing.kind not in kinds:
            continue
        for path in listing.stale if stale_only else listing.files:
            try:
                path.unlink()
                n += 1
            except FileNotFoundError:  # removed meanwhile (a concurrent clear)
                pass
    return n


def _human(size: int) -> str:
    value = float(size)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} GiB"  # pragma: no cover - the loop returns


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv cache [list | clear [--stale] [--only snapshots|kernels]]`` (module docstring)."""
    p = argparse.ArgumentParser(
        prog="flockenv cache",
        description="List or clear what flockenv caches outside a checkout: warm-start "
        "snapshots ($FLOCKENV_CACHE, default ~/.cache/flockenv) and numba's compiled "
        "kernels. Stale entries (computed by other code) are never served.",
    )
    p.add_argument("action", nargs="?", choices=("list", "clear"), default="list")
    p.add_argument("--stale", action="store_true", help="clear: only stale entries")
    p.add_argument("--only", choices=("snapshots", "kernels"), help="one cache instead of both")
    p.add_argument("--json", action="store_true", help="list: machine-readable output")
    args = p.parse_args(argv)
    kinds = (args.only,) if args.only else ("snapshots", "kernels")
    if args.action == "clear":
        n = clear(stale_only=args.stale, kinds=kinds)
        what = "stale " if args.stale else ""
        print(f"removed {n} {what}cache file(s) ({', '.join(kinds)})")
        return 0
    rows = [x for x in listings() if x.kind in kinds]
    if args.json:
        print(
            json.dumps(
                [
                    {
                        "kind": x.kind,
                        "where": [str(w) for w in x.where],
                        "entries": len(x.files),
                        "stale": len(x.stale),
                        "bytes": x.size,
                    }
                    for x in rows
                ],
                indent=1,
            )
        )
        return 0
    for x in rows:
        where = ", ".join(str(w) for w in x.where) or "(none)"
        print(
            f"{x.kind:<9}  {len(x.files):5d} entries  {_human(x.size):>10}  "
            f"{len(x.stale):5d} stale  {where}"
        )
    if any(x.stale for x in rows):
        print("stale entries are never served; `flockenv cache clear --stale` removes them")
    return 0


__all__ = [
    "CacheListing",
    "cache_root",
    "clear",
    "list_kernels",
    "list_snapshots",
    "listings",
    "main",
    "snapshot_dir",
    "snapshot_is_current",
]
