"""flockenv._jit_cache: an edit of a module that a cached kernel compiles in reaches the kernel."""

import subprocess
import sys
from pathlib import Path

import pytest

from flockenv._jit_cache import STAMP_NAME, purge_stale_caches

ROOT = Path(__file__).resolve().parents[2]

# A kernel in a.py that compiles in b.f (as the step kernel compiles in the noise).
A = """
from numba import njit
from pkg.b import f

@njit(cache=True)
def k(x):
    return f(x) + 1.0
"""
B = """
from numba import njit

@njit(cache=True, inline="always")
def f(x):
    return x * {factor}
"""


@pytest.fixture(autouse=True)
def _numba_caches_beside_the_sources(monkeypatch):
    # The subprocesses of these tests run without NUMBA_CACHE_DIR (their environment is
    # given), so numba caches their kernels in __pycache__ beside the sources; the purges
    # called in this process must look there too, whatever NUMBA_CACHE_DIR this run has
    # (CI sets one). numba read the variable at import: its config is what counts.
    from numba.core import config

    monkeypatch.setattr(config, "CACHE_DIR", "")


def _package(tmp_path: Path, purge: bool) -> Path:
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    init = "from flockenv._jit_cache import purge_stale_caches\n"
    init += "from pathlib import Path\npurge_stale_caches(Path(__file__).parent)\n" if purge else ""
    (pkg / "__init__.py").write_text(init)
    (pkg / "a.py").write_text(A)
    (pkg / "b.py").write_text(B.format(factor=2.0))
    return pkg


def _run(tmp_path: Path) -> float:
    code = "from pkg.a import k; print(k(3.0))"
    env_path = f"{tmp_path}:{ROOT}"
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        cwd=tmp_path,
        env={"PYTHONPATH": env_path, "PATH": "/usr/bin:/bin"},
    )
    return float(res.stdout.strip().splitlines()[-1])


def test_edit_of_an_inlined_module_recompiles_the_cached_kernel(tmp_path):
    pkg = _package(tmp_path, purge=True)
    assert _run(tmp_path) == 7.0  # compiled and cached
    assert _run(tmp_path) == 7.0  # loaded from the cache
    assert list((pkg / "__pycache__").glob("a.k-*.nbi"))
    stamp = (pkg / "__pycache__" / STAMP_NAME).read_text()
    (pkg / "b.py").write_text(B.format(factor=5.0))  # same size: only the constant changes
    assert _run(tmp_path) == 16.0
    assert (pkg / "__pycache__" / STAMP_NAME).read_text() != stamp
    # A current cache is left alone.
    assert purge_stale_caches(pkg) == []


def test_without_the_purge_numba_keeps_the_stale_kernel(tmp_path):
    # Why the purge exists: numba keys a.k's cache on a.py only. (If a numba release
    # tracks such dependencies itself, this test fails and the purge may go.)
    pkg = _package(tmp_path, purge=False)
    assert _run(tmp_path) == 7.0
    (pkg / "b.py").write_text(B.format(factor=5.0))
    assert _run(tmp_path) == 7.0


def test_only_the_packages_kernel_files_are_removed(tmp_path):
    pkg = _package(tmp_path, purge=True)
    _run(tmp_path)
    cache = pkg / "__pycache__"
    other = cache / "elsewhere.k-3.py311.nbi"  # another module's cache file in the folder
    other.write_bytes(b"x")
    (cache / STAMP_NAME).write_text("0" * 64 + "\n")  # sources changed since
    removed = purge_stale_caches(pkg)
    assert removed and all(p.name.split(".", 1)[0] in {"a", "b"} for p in removed)
    assert other.exists()
    assert not list(cache.glob("a.*.nb?"))


def test_edit_of_a_constant_module_a_kernel_imports_recompiles_it(tmp_path):
    # A kernel compiles in the value of a global imported from a module with no kernel
    # of its own (as the feature kernel reads flockenv.env.spaces.NBR_COUNT_CAP): an edit
    # of that module must purge the cached kernel too.
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text(
        "from pathlib import Path\nfrom flockenv._jit_cache import purge_stale_caches\n"
        "purge_stale_caches(Path(__file__).parent)\n"
    )
    (pkg / "a.py").write_text(
        "from numba import njit\nfrom pkg.c import K\n\n"
        "@njit(cache=True)\ndef k(x):\n    return x * K\n"
    )
    (pkg / "c.py").write_text("K = 2.0\n")
    assert _run(tmp_path) == 6.0
    assert _run(tmp_path) == 6.0  # from the cache
    (pkg / "c.py").write_text("K = 5.0\n")
    assert _run(tmp_path) == 15.0
