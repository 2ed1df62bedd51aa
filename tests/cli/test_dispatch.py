"""The CLI's dispatch: one plain-import loader per command, lazy, every name kept."""

import ast
import inspect
import os
import subprocess
import sys
import textwrap
from importlib.metadata import entry_points
from pathlib import Path

import pytest

from flockenv import cli

ROOT = Path(__file__).resolve().parents[2]


def _imported(func) -> set[str]:
    """The modules a function imports with plain statements (``from a import b``: ``a.b``)."""
    names = set()
    for node in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(func)))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            names |= {f"{node.module}.{a.name}" for a in node.names}
    return names


def test_every_delegated_command_has_a_loader_importing_its_module():
    assert set(cli._LOADERS) == set(cli.DELEGATED)
    for command, loader in cli._LOADERS.items():
        assert _imported(loader) == {cli.DELEGATED[command]}, command


def test_the_lab_loaders_check_the_marker_before_the_submodule():
    # A foreign `agents`/`baselines` must be refused before its submodule is looked up.
    for command, module in cli.DELEGATED.items():
        top = module.split(".")[0]
        if top == "flockenv":
            continue
        calls = [
            n.func.id
            for n in ast.walk(ast.parse(textwrap.dedent(inspect.getsource(cli._LOADERS[command]))))
            if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
        ]
        assert calls[:1] == [f"_own_{top}"], command


def test_importing_the_cli_loads_no_command():
    code = (
        "import sys, flockenv.cli; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in "
        "('torch', 'stable_baselines3', 'agents', 'baselines', 'gymnasium', 'pettingzoo')))"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("command", sorted(cli.DELEGATED))
def test_every_command_answers_help(command, capsys):
    with pytest.raises(SystemExit) as stop:
        cli.main([command, "--help"])
    assert stop.value.code == 0
    assert capsys.readouterr().out.startswith(f"usage: flockenv {command}")


def test_python_dash_m_and_the_console_script_reach_the_same_main():
    (script,) = [ep for ep in entry_points(group="console_scripts") if ep.name == "flockenv"]
    assert script.value == "flockenv.cli:main" and script.load() is cli.main
    r = subprocess.run(
        [sys.executable, "-m", "flockenv", "cache", "--help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("usage: flockenv cache")
