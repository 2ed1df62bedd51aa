"""The benchmarks' baseline: flockenv at a pinned git revision, timed beside the live code.

A speed-up is a ratio measured on one machine under one load: the benchmarks time the
live engine and the engine of :data:`BASELINE_REV` in the same run, in alternating
windows. The baseline's code is not kept in the repository; it is checked out at bench
time into a temporary ``git worktree`` (``git archive`` into a temporary folder if a
worktree cannot be added), as asv does, and removed afterwards, on error too.

The two trees never share a process. Both are a package named ``flockenv`` and both
compile numba kernels; one interpreter holding both would need one of them renamed,
and any import resolved at run time (inside a function) would cross into the other.
So :class:`Baseline` starts a worker process with the checked-out tree first on its
``sys.path`` and its own numba cache (``NUMBA_CACHE_DIR`` in the temporary folder:
the revision's kernels never load or overwrite the live tree's cache files). The
benchmark asks the worker to run a *window* -- a function of :mod:`windows` that builds
or steps the baseline's objects and times itself -- and runs the live window in its own
process; the windows alternate and never overlap, with the numba thread count the
benchmark had set when it asked.

Usage::

    with Baseline() as base:
        rate, rebuilds = base.call("windows:engine_rate", 32, 500)
"""

from __future__ import annotations

import atexit
import contextlib
import os
import pickle
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

#: The engine the benchmarks measure against: the parent of d403f2c ("Engine: interior
#: birds skip the periodic fold ...", December 16 2026), i.e. the engine and the C(r)
#: estimator just before issue #12's speed-ups. d403f2c froze exactly these sources in
#: ``benchmarks/frozen/`` (``flockenv/sim/{integrate, rng, neighbors, cells,
#: neighbour_list, simulation, jit, space}.py`` and ``flockenv/observables/
#: {correlation, _correlation_kernels}.py``: equal to this revision's but for the
#: imports), so the ratios of the README and the study pages keep their meaning.
BASELINE_REV = "3011dbb0d213ded6e24878c603a1429b3f038ed9"

HERE = Path(__file__).resolve().parent
REPO = HERE.parent


class BaselineError(RuntimeError):
    """The baseline cannot be checked out, or its worker failed."""


def _git(*args: str, repo: Path = REPO, **kwargs: Any) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(repo), *args], check=True, **kwargs)


def _missing(rev: str, why: str) -> BaselineError:
    return BaselineError(
        f"{why}: run from a git checkout with its history (a shallow clone may lack it: "
        f"git fetch --unshallow); the baseline is revision {rev}"
    )


@contextlib.contextmanager
def checkout(rev: str = BASELINE_REV, repo: Path = REPO) -> Iterator[Path]:
    """The tree of revision ``rev`` in a temporary folder, removed on exit.

    Args:
        rev: a commit of ``repo``.
        repo: the git checkout to take it from.

    Yields:
        The root of the checked-out tree (it holds ``flockenv/``).

    Raises:
        BaselineError: git is not installed, ``repo`` is not a git checkout, or it
            does not hold ``rev``.
    """
    if shutil.which("git") is None:
        raise _missing(rev, "git is not installed")
    try:
        _git("rev-parse", "--git-dir", repo=repo, capture_output=True)
    except subprocess.CalledProcessError:
        raise _missing(rev, f"{repo} is not a git checkout") from None
    try:
        _git(
            "rev-parse", "--verify", "--quiet", f"{rev}^{{commit}}", repo=repo, capture_output=True
        )
    except subprocess.CalledProcessError:
        raise _missing(rev, f"{repo} has no commit {rev}") from None
    tmp = Path(tempfile.mkdtemp(prefix="flockenv-baseline-"))
    tree = tmp / "tree"
    worktree = False
    try:
        try:
            _git("worktree", "add", "--detach", str(tree), rev, repo=repo, capture_output=True)
            worktree = True
        except subprocess.CalledProcessError:
            # E.g. a read-only .git: the files of the revision are enough.
            shutil.rmtree(tree, ignore_errors=True)
            tree.mkdir()
            archive = subprocess.Popen(
                ["git", "-C", str(repo), "archive", rev, "flockenv"], stdout=subprocess.PIPE
            )
            subprocess.run(["tar", "-x", "-C", str(tree)], stdin=archive.stdout, check=True)
            archive.stdout.close()
            if archive.wait() != 0:
                raise BaselineError(f"git archive {rev} failed") from None
        yield tree
    finally:
        if worktree:
            # Also drops the worktree's entry under .git/worktrees.
            done = subprocess.run(
                ["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)],
                capture_output=True,
            )
            if done.returncode != 0:
                shutil.rmtree(tree, ignore_errors=True)
                subprocess.run(["git", "-C", str(repo), "worktree", "prune"], capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


# The worker's first lines: the checked-out tree ahead of everything (the editable
# install's finder comes after sys.path, so the tree's flockenv wins), this folder
# next (for `windows` and this module), and no entry for the live repository.
_BOOT = """\
import sys
tree, here, live = sys.argv[1:4]
sys.path[:] = [tree, here] + [p for p in sys.path if p not in ('', live)]
import baseline
baseline._serve(tree)
"""


class Baseline:
    """A worker process running flockenv at :data:`BASELINE_REV`; a context manager.

    Args:
        rev: the revision to check out (default :data:`BASELINE_REV`).
        repo: the git checkout holding it.

    Attributes:
        rev: the revision.
        tree: the checked-out tree (``None`` until entered).
        flockenv_file: ``flockenv.__file__`` as the worker imported it (inside ``tree``).
    """

    def __init__(self, rev: str = BASELINE_REV, repo: Path = REPO) -> None:
        self.rev = rev
        self.repo = repo
        self.tree: Path | None = None
        self.flockenv_file: str | None = None
        self._stack: contextlib.ExitStack | None = None
        self._proc: subprocess.Popen | None = None
        self._old_sigterm: Any = None

    def __enter__(self) -> Baseline:
        self._stack = contextlib.ExitStack()
        try:
            self._catch_sigterm()
            self.tree = self._stack.enter_context(checkout(self.rev, self.repo))
            self._start()
        except BaseException:
            self.close()
            raise
        atexit.register(self.close)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _catch_sigterm(self) -> None:
        # A benchmark killed with SIGTERM unwinds through close(): the temporary
        # worktree and its .git entry go too (SIGKILL leaves them; `git worktree prune`).
        if threading.current_thread() is not threading.main_thread():
            return
        if signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old_sigterm = signal.SIG_DFL

            def stop(signum: int, frame: object) -> None:
                raise SystemExit(128 + signum)

            signal.signal(signal.SIGTERM, stop)

    def _start(self) -> None:
        assert self.tree is not None
        scratch = self.tree.parent
        env = {
            **os.environ,
            # The revision's kernels compile into their own cache: never the live
            # tree's files, and nothing of it outlives the run.
            "NUMBA_CACHE_DIR": str(scratch / "numba-cache"),
            "FLOCKENV_CACHE": str(scratch / "flockenv-cache"),
        }
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _BOOT, str(self.tree), str(HERE), str(self.repo)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            cwd=self.tree,
            env=env,
        )
        hello = self._receive("start")
        self.flockenv_file = hello["flockenv"]
        if not Path(self.flockenv_file).resolve().is_relative_to(self.tree.resolve()):
            raise BaselineError(
                f"the baseline worker imported flockenv from {self.flockenv_file}, "
                f"not from the checkout of {self.rev} at {self.tree}"
            )

    def _receive(self, what: str) -> Any:
        assert self._proc is not None and self._proc.stdout is not None
        try:
            status, value = pickle.load(self._proc.stdout)
        except EOFError:
            code = self._proc.wait()
            raise BaselineError(
                f"the baseline worker ({self.rev}) exited with code {code} during {what} "
                f"(its stderr is above)"
            ) from None
        if status == "error":
            raise BaselineError(f"baseline ({self.rev}) {what} failed:\n{value}")
        return value

    def call(self, func: str, *args: Any, **kwargs: Any) -> Any:
        """Run ``module:function(*args, **kwargs)`` in the worker and return its result.

        The worker imports ``module`` from ``benchmarks/`` (its ``flockenv`` is the
        revision's) and first sets numba's thread count to this process's, when this
        process has numba loaded. Arguments and result travel pickled.

        Args:
            func: ``"module:function"``, e.g. ``"windows:engine_rate"``.
            *args: positional arguments.
            **kwargs: keyword arguments.

        Returns:
            The function's return value.

        Raises:
            BaselineError: the worker is not running, or the function raised (the
                message holds the worker's traceback).
        """
        if self._proc is None or self._proc.stdin is None:
            raise BaselineError("the baseline worker is not running (use `with Baseline()`)")
        numba = sys.modules.get("numba")
        threads = numba.get_num_threads() if numba is not None else None
        pickle.dump((func, args, kwargs, threads), self._proc.stdin)
        self._proc.stdin.flush()
        return self._receive(func)

    def close(self) -> None:
        """Stop the worker and remove the checkout (idempotent)."""
        atexit.unregister(self.close)
        proc, self._proc = self._proc, None
        if proc is not None:
            with contextlib.suppress(OSError):
                proc.stdin.close()  # the worker's read ends: it exits
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            proc.stdout.close()
        stack, self._stack = self._stack, None
        try:
            if stack is not None:
                stack.close()
        finally:
            if self._old_sigterm is not None:
                signal.signal(signal.SIGTERM, self._old_sigterm)
                self._old_sigterm = None


def _serve(tree: str) -> None:
    """The worker's loop: read ``(func, args, kwargs, threads)``, answer ``(status, value)``."""
    import importlib
    import traceback

    # Requests on stdin, answers on the original stdout; anything the code prints
    # (Python or C level) goes to stderr instead of corrupting the answers.
    requests = sys.stdin.buffer
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())

    def answer(status: str, value: Any) -> None:
        pickle.dump((status, value), answers)
        answers.flush()

    try:
        import flockenv
    except BaseException:
        answer("error", traceback.format_exc())
        return
    answer("ok", {"flockenv": flockenv.__file__, "tree": tree})
    while True:
        try:
            func, args, kwargs, threads = pickle.load(requests)
        except EOFError:
            return
        try:
            if threads is not None:
                import numba

                numba.set_num_threads(threads)
            module, _, name = func.partition(":")
            value = getattr(importlib.import_module(module), name)(*args, **kwargs)
        except Exception:
            answer("error", traceback.format_exc())
        else:
            answer("ok", value)
