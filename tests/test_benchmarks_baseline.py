"""The benchmarks' baseline is flockenv at a pinned revision, checked out for the run.

Needs git and the repository's history (CI runs from a git clone): without git these
tests fail, they are not skipped, because the benchmarks would fail the same way. A
shallow clone (``git clone --depth``) holds no old revision by construction: there the
tests are skipped with that reason (``git fetch --unshallow`` brings the history).
"""

import importlib.util
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location(
    "bench_baseline", ROOT / "benchmarks" / "baseline.py"
)
baseline = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(baseline)


def _shallow() -> bool:
    out = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--is-shallow-repository"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return out.strip() == "true"


pytestmark = pytest.mark.skipif(
    _shallow(), reason="a shallow clone has no pinned baseline revision (git fetch --unshallow)"
)


def _worktrees() -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), "worktree", "list", "--porcelain"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout


def test_the_worker_imports_the_pinned_revision_and_the_checkout_goes_afterwards():
    rev = baseline.BASELINE_REV
    with baseline.Baseline() as base:
        tree = base.tree
        head = subprocess.run(
            ["git", "-C", str(tree), "rev-parse", "HEAD"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
        assert head == rev
        assert str(tree) in _worktrees()
        engine = Path(base.call("windows:module_file", "flockenv.sim.simulation"))
        assert engine.is_relative_to(tree) and not engine.is_relative_to(ROOT)
        assert Path(base.flockenv_file).is_relative_to(tree)
        # The engine the worker runs is the revision's source, not the live one.
        old = subprocess.run(
            ["git", "-C", str(ROOT), "show", f"{rev}:flockenv/sim/simulation.py"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        assert engine.read_text() == old
        assert old != (ROOT / "flockenv" / "sim" / "simulation.py").read_text()
        # Its numba cache is its own, inside the temporary folder.
        cache = Path(base.call("os:getenv", "NUMBA_CACHE_DIR"))
        assert cache.is_relative_to(tree.parent)
    assert not tree.parent.exists()
    assert str(tree) not in _worktrees()


def test_an_error_in_the_block_still_removes_the_checkout():
    with pytest.raises(baseline.BaselineError, match="ZeroDivisionError"):
        with baseline.Baseline() as base:
            tree = base.tree
            base.call("operator:truediv", 1, 0)
    assert not tree.parent.exists()
    assert str(tree) not in _worktrees()


def test_a_missing_revision_names_it():
    rev = "0" * 40
    with pytest.raises(baseline.BaselineError, match=f"git checkout.*baseline is revision {rev}"):
        with baseline.Baseline(rev=rev):
            pass
