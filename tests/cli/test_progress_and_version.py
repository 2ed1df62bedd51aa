"""Bugs 6-7: ``flockenv --version``; no progress bars into logs."""

import sys

import pytest

from flockenv.cli import main
from flockenv.io import progress_enabled
from flockenv.parallel import run_jobs
from flockenv.provenance import __version__, code_version


def test_version(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"flockenv {__version__}")
    git = code_version().get("git")
    if git:
        assert git.split("+")[0] in out


class _Tty:
    def isatty(self):
        return True

    def write(self, s):
        return len(s)

    def flush(self):
        pass


def test_progress_enabled(monkeypatch):
    monkeypatch.delenv("FLOCKENV_PROGRESS", raising=False)
    monkeypatch.delitem(sys.modules, "ipykernel", raising=False)
    assert not progress_enabled(False)
    monkeypatch.setattr(sys, "stderr", _Tty())
    assert progress_enabled(True)
    monkeypatch.setenv("FLOCKENV_PROGRESS", "0")
    assert not progress_enabled(True)
    monkeypatch.setattr(sys, "stderr", open(__file__))  # noqa: SIM115 - not a terminal
    try:
        monkeypatch.delenv("FLOCKENV_PROGRESS")
        assert not progress_enabled(True)
        monkeypatch.setenv("FLOCKENV_PROGRESS", "1")
        assert progress_enabled(True) and not progress_enabled(False)
    finally:
        sys.stderr.close()
    monkeypatch.setattr(sys, "stderr", None)
    monkeypatch.delenv("FLOCKENV_PROGRESS")
    assert not progress_enabled(True)


def _square(x):
    return x * x


def test_run_jobs_bar_only_when_asked_or_on_a_terminal(capsys, monkeypatch):
    monkeypatch.delenv("FLOCKENV_PROGRESS", raising=False)
    assert run_jobs(_square, [1, 2, 3], progress=True) == [1, 4, 9]
    assert capsys.readouterr().err == ""  # captured stderr is not a terminal
    monkeypatch.setenv("FLOCKENV_PROGRESS", "1")
    assert run_jobs(_square, [1, 2, 3], progress=True, desc="sq") == [1, 4, 9]
    assert "sq" in capsys.readouterr().err


@pytest.mark.parametrize("forced,shown", [("", False), ("1", True)])
def test_simulate_bar_not_written_to_a_log(capsys, tmp_path, monkeypatch, forced, shown):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("FLOCKENV_PROGRESS", forced)
    assert main(["simulate", "L=4", "run.steps=100", "run.thermalize=0"]) == 0
    err = capsys.readouterr().err
    assert ("\r" in err or "step" in err) is shown, err
