"""Where a result came from: the package version, the git commit, and the code that computed it.

Base layer (standard library only), so the engine's outputs, the env's snapshot cache
keys and the scripts' run records all describe the code the same way.

Two kinds of identity:

* :func:`code_version` / :func:`code_id`: the package version and git commit, for the
  record of a run (what a person reads);
* :func:`code_key`: a digest of the *source files* that compute one kind of result
  (:data:`CODE_SCOPES`) and of the versions of the compiled libraries they run on. Every
  on-disk cache and result store is keyed by it, so that an entry written by other code
  is never served: an edit to the noise generator changes the key of every snapshot and
  simulation result, while an edit to the README or to a training script does not. It
  reads sources, not the git state, so a machine without git (a wheel install) keys the
  same way as a checkout of the same code.
"""

from __future__ import annotations

import hashlib
import importlib.util
import subprocess
import sys
from collections.abc import Iterable
from functools import cache
from importlib import metadata
from pathlib import Path

#: The package version (also ``flockenv.__version__``).
__version__ = "0.2.0"


def code_version() -> dict[str, str]:
    """Package version and, when run from a git checkout, the commit (``+dirty`` if modified).

    Returns:
        ``{"flockenv": "0.2.0", "git": "<sha>[+dirty]"}``; ``git`` is missing outside a
        checkout or without git.
    """
    out = {"flockenv": __version__}
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if sha.returncode == 0:
            dirty = subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"],
                cwd=here,
                capture_output=True,
                text=True,
                timeout=5,
            )
            out["git"] = sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return out


def code_id() -> str:
    """One string for the code: the git commit (``+dirty`` if modified), else the version."""
    v = code_version()
    return v.get("git", v["flockenv"])


#: The modules (or packages: every ``.py`` below them) whose sources compute each kind of
#: cached result. ``physics``: a trajectory of the engine (kernels, noise, state);
#: ``snapshot``: a warm-start state (:mod:`flockenv.env.snapshots`); ``simulate``: a
#: ``flockenv simulate`` output and the sweep, frontier and paper stores built of them
#: (the observables give its time series).
CODE_SCOPES: dict[str, tuple[str, ...]] = {
    "physics": ("flockenv.sim",),
    "snapshot": ("flockenv.sim", "flockenv.env.snapshots", "flockenv.io"),
    "simulate": ("flockenv.sim", "flockenv.observables", "flockenv.simulate", "flockenv.io"),
}

#: Distributions whose versions enter every :func:`code_key`: numba compiles the
#: kernels (another LLVM may round differently), numpy runs the rest.
COMPILED_LIBRARIES = ("numba", "llvmlite", "numpy")


def module_sources(modules: Iterable[str]) -> list[Path]:
    """The ``.py`` files of ``modules`` (a package stands for every file below it), sorted.

    Args:
        modules: dotted names (``"flockenv.sim"``, ``"flockenv.env.snapshots"``).

    Raises:
        ModuleNotFoundError: a name that does not resolve to a module.
    """
    files: set[Path] = set()
    here = Path(__file__).resolve().parent
    for name in modules:
        head, _, rest = name.partition(".")
        if head == "flockenv":  # found on disk: no import of the parent packages
            base = here.joinpath(*rest.split(".")) if rest else here
            roots = [base] if base.is_dir() else []
            origin = base.with_suffix(".py") if not roots else None
            if origin is not None and not origin.is_file():
                raise ModuleNotFoundError(f"code_key: no module named {name!r}", name=name)
        else:
            spec = importlib.util.find_spec(name)
            if spec is None or spec.origin is None:
                raise ModuleNotFoundError(f"code_key: no module named {name!r}", name=name)
            roots = [Path(r) for r in spec.submodule_search_locations or []]
            origin = None if roots else Path(spec.origin)
        for root in roots:  # a package: all of its sources
            files.update(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
        if origin is not None:
            files.add(origin)
    return sorted(p.resolve() for p in files)


def source_digest(files: Iterable[Path], root: Path | None = None) -> str:
    """SHA-256 of the files' contents and paths, and of the compiled libraries' versions.

    The paths enter relative to ``root``; the versions are those of
    :data:`COMPILED_LIBRARIES` and of Python.

    Args:
        files: source files (order does not matter: they are sorted).
        root: what the recorded paths are relative to (default: the folder above the
            ``flockenv`` package, so that a moved checkout keys the same).

    Returns:
        24 hex digits.
    """
    root = Path(root) if root is not None else Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for lib in COMPILED_LIBRARIES:
        try:
            version = metadata.version(lib)
        except metadata.PackageNotFoundError:
            version = "absent"
        h.update(f"{lib}={version}\0".encode())
    h.update(f"python={sys.version_info[0]}.{sys.version_info[1]}\0".encode())
    for path in sorted(Path(p).resolve() for p in files):
        try:
            rel = path.relative_to(root).as_posix()
        except ValueError:
            rel = path.name
        h.update(rel.encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    return h.hexdigest()[:24]


@cache
def code_key(scope: str) -> str:
    """Digest of the code that computes results of ``scope`` (module docstring).

    Computed once per process (the sources do not change under a running program).

    Args:
        scope: a key of :data:`CODE_SCOPES`.

    Returns:
        24 hex digits; equal on two machines exactly when the scope's sources and the
        compiled libraries' versions are equal.

    Raises:
        KeyError: an unknown scope.
    """
    if scope not in CODE_SCOPES:
        raise KeyError(f"code_key: unknown scope {scope!r}; one of {sorted(CODE_SCOPES)}")
    return source_digest(module_sources(CODE_SCOPES[scope]))


__all__ = [
    "CODE_SCOPES",
    "COMPILED_LIBRARIES",
    "__version__",
    "code_id",
    "code_key",
    "code_version",
    "module_sources",
    "source_digest",
]
