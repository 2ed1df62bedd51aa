"""Keep numba's on-disk kernel cache in step with the package's kernel sources.

Numba's ``cache=True`` keys a compiled kernel on its own source file (modification
time and size) and bytecode only. A kernel that compiles in functions of another
module -- the step kernel inlines the noise generator of ``flockenv.sim.rng``, the
feature kernels the periodic fold of ``flockenv.sim.space`` -- keeps its old machine
code after an edit or an upgrade of that other module, and silently runs the old
physics. :func:`purge_stale_caches` runs when ``flockenv`` is imported, before any
kernel is called (numba loads a cached kernel at its first call, not at its
definition): it hashes the sources of every module that defines kernels and, where
the hash differs from the one recorded in a cache folder, deletes that folder's
cached kernels of those modules, so that each is compiled afresh on first use.

The cache folder of a source folder is the one numba itself picks (the first of its
locators that can serve the file: ``NUMBA_CACHE_DIR``, ``__pycache__`` next to the
source, or the user-wide cache). Only files named after the package's own kernel
modules are removed.
"""

from __future__ import annotations

import hashlib
import os
import re
from pathlib import Path

#: Name of the file, in each cache folder, that records the kernel sources' hash.
STAMP_NAME = "flockenv-kernel-sources.sha256"


def _kernel_modules(package_dir: Path) -> dict[Path, bytes]:
    """The package's ``.py`` files that define numba kernels, with their sources.

    A kernel module mentions ``njit``; each file is read once, for this test and the hash.
    """
    out = {}
    for path in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in path.parts:
            continue
        try:
            src = path.read_bytes()
        except OSError:  # pragma: no cover - unreadable file: numba could not cache it either
            continue
        if b"njit" in src:
            out[path] = src
    return out


def _imported_sources(package_dir: Path, modules: dict[Path, bytes]) -> dict[Path, bytes]:
    """The package modules that kernel modules import from (``from flockenv.x import``).

    A kernel compiles in the *values* of the globals it reads, such as a constant imported
    from a module that defines no kernel (``flockenv.env.spaces.NBR_COUNT_CAP`` in the
    feature kernel): an edit there must purge the kernels too, so those sources enter the
    hash beside the kernel modules' own.
    """
    pkg = re.escape(package_dir.name.encode())
    from_import = re.compile(rb"^\s*from\s+(" + pkg + rb"(?:\.\w+)*)\s+import", re.MULTILINE)
    out: dict[Path, bytes] = {}
    for src in modules.values():
        for name in from_import.findall(src):
            parts = name.decode().split(".")[1:]
            base = package_dir.joinpath(*parts)
            for path in (base.with_suffix(".py"), base / "__init__.py"):
                if path.is_file() and path not in modules and path not in out:
                    out[path] = path.read_bytes()
                    break
    return out


def _sources_hash(package_dir: Path, modules: dict[Path, bytes]) -> str:
    h = hashlib.sha256()
    everything = {**modules, **_imported_sources(package_dir, modules)}
    for path, src in sorted(everything.items()):
        h.update(str(path.relative_to(package_dir)).encode())
        h.update(b"\0")
        h.update(src)
        h.update(b"\0")
    return h.hexdigest()


def _probe() -> None:  # pragma: no cover - never called: a function for numba's locators
    return None


def _cache_dir(source: Path) -> Path | None:
    """The folder numba caches kernels of ``source`` in (``None``: numba cannot cache)."""
    try:
        from numba.core.caching import CacheImpl
    except ImportError:  # pragma: no cover - numba without this internal: leave the cache be
        return None
    for cls in CacheImpl._locator_classes:
        try:
            locator = cls.from_function(_probe, str(source))
        except Exception:  # noqa: BLE001 - a locator that cannot serve this file
            continue
        if locator is not None:
            return Path(locator.get_cache_path())
    return None


def _cache_folders(package_dir: Path) -> tuple[str, dict[Path, set[str]]]:
    # The sources' digest, and each cache folder with the kernel modules cached in it.
    modules = _kernel_modules(package_dir)
    digest = _sources_hash(package_dir, modules) if modules else ""
    by_dir: dict[Path, set[str]] = {}
    for path in modules:
        folder = _cache_dir(path)
        if folder is not None:
            by_dir.setdefault(folder, set()).add(path.stem)
    return digest, by_dir


def _is_kernel_file(entry: Path, stems: set[str]) -> bool:
    # Numba names cache files "<module>.<qualname>-<line>.py<ver>.{nbi,nbc}".
    return entry.suffix in (".nbi", ".nbc") and entry.name.split(".", 1)[0] in stems


def kernel_cache_files(package_dir: Path | None = None) -> dict[Path, tuple[list[Path], bool]]:
    """Numba's cache files of the package's kernel modules, by cache folder.

    Args:
        package_dir: the package folder (default: ``flockenv``'s).

    Returns:
        ``{folder: (files, current)}`` for every folder that exists; ``current`` is
        whether the folder's stamp records the present kernel sources (after
        :func:`purge_stale_caches`, which runs at import, every folder is current).
    """
    package_dir = Path(package_dir or Path(__file__).resolve().parent)
    digest, by_dir = _cache_folders(package_dir)
    out: dict[Path, tuple[list[Path], bool]] = {}
    for folder, stems in by_dir.items():
        if not folder.is_dir():
            continue
        try:
            current = (folder / STAMP_NAME).read_text(encoding="ascii").strip() == digest
        except OSError:
            current = False
        files = sorted(e for e in folder.iterdir() if _is_kernel_file(e, stems))
        out[folder] = (files, current)
    return out


def purge_stale_caches(package_dir: Path | None = None) -> list[Path]:
    """Delete cached kernels compiled from kernel sources other than the present ones.

    Args:
        package_dir: the package folder (default: ``flockenv``'s).

    Returns:
        The cache files removed (empty when every cache folder was current).
    """
    if os.environ.get("NUMBA_DISABLE_JIT") == "1":
        return []
    package_dir = Path(package_dir or Path(__file__).resolve().parent)
    digest, by_dir = _cache_folders(package_dir)
    if not by_dir:
        return []
    removed: list[Path] = []
    for folder, stems in by_dir.items():
        stamp = folder / STAMP_NAME
        try:
            if stamp.read_text(encoding="ascii").strip() == digest:
                continue
        except OSError:
            pass  # no stamp yet: whatever is cached there is of unknown sources
        if not folder.is_dir():
            continue
        for entry in folder.iterdir():
            if _is_kernel_file(entry, stems):
                try:
                    entry.unlink()
                    removed.append(entry)
                except OSError:  # pragma: no cover - e.g. removed by a concurrent import
                    pass
        try:
            tmp = folder / f"{STAMP_NAME}.{os.getpid()}"
            tmp.write_text(digest + "\n", encoding="ascii")
            os.replace(tmp, stamp)
        except OSError:  # pragma: no cover - read-only cache folder: purge again next time
            pass
    return removed
