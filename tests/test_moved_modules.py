"""One shape per workflow: the 0.2 module paths are thin aliases of the sub-packages.

Every old path still imports for one release: it warns (``DeprecationWarning``, naming
the new path and 0.4) and gives the new module itself, so private names, module state
(caches, the worker's envs) and pickling by reference are the new module's. Nothing in
the project imports an old path, so the warnings never fire in normal use.
"""

import ast
import importlib
import pickle
import pkgutil
import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Old module -> the module it became (the same object once imported).
ALIASES = {
    "agents.train_config": "agents.train.config",
    "agents.search_config": "agents.search.config",
    "agents.search_eval": "agents.search.eval",
    "agents.search_cma": "agents.search.cma",
    "agents.search_report": "agents.search.report",
    "agents.search_law": "agents.search",
    "agents.analyze_config": "agents.analyze.config",
    "agents.analyze_eval": "agents.analyze.eval",
    "agents.analyze_shape": "agents.analyze.shape",
    "agents.analyze_report": "agents.analyze.report",
    "agents.frontier_config": "agents.frontier.config",
    "agents.frontier_run": "agents.frontier.runs",
    "agents.frontier_report": "agents.frontier.report",
    "agents.credit_diagnostics": "agents.diagnostics.credit",
    "baselines.eval_config": "baselines.evaluate.config",
    "baselines.eval_run": "baselines.evaluate.run",
    "baselines.eval_report": "baselines.evaluate.report",
}
#: Split in two: the training went to agents.train.run, the command to agents.train.
COMPOSED = {"agents.train_ppo": ("agents.train.run", "agents.train")}
OLD = {*ALIASES, *COMPOSED}
#: The workflows' sub-packages (each: the command in __init__, python -m runs it).
WORKFLOWS = ["agents.train", "agents.search", "agents.analyze", "agents.frontier"]
WORKFLOWS += ["agents.es", "baselines.evaluate"]


def _forget(name):
    """Drop ``name`` from ``sys.modules`` and its parent, so the next import runs it."""
    sys.modules.pop(name, None)
    parent, _, leaf = name.rpartition(".")
    if parent in sys.modules:
        vars(sys.modules[parent]).pop(leaf, None)


def _new_modules():
    names = []
    for pkg in ("agents", "baselines"):
        path = [str(ROOT / pkg)]
        for m in pkgutil.walk_packages(path, prefix=f"{pkg}."):
            if m.name not in OLD and not m.name.endswith("__main__"):
                names.append(m.name)
    return sorted(names)


@pytest.mark.parametrize("old", sorted(ALIASES))
def test_an_old_path_warns_and_is_the_new_module(old):
    new = importlib.import_module(ALIASES[old])
    _forget(old)
    try:
        pattern = rf"{re.escape(old)} is deprecated .*0\.4: import {re.escape(new.__name__)}$"
        with pytest.warns(DeprecationWarning, match=pattern):
            mod = importlib.import_module(old)
        assert mod is new and sys.modules[old] is new
        # the `from package import module` spelling gives it too
        parent, _, leaf = old.rpartition(".")
        assert getattr(importlib.import_module(parent), leaf) is new
    finally:
        _forget(old)


def test_module_state_is_shared_through_an_alias():
    from baselines.evaluate import run as eval_run

    _forget("baselines.eval_run")
    with pytest.warns(DeprecationWarning):
        import baselines.eval_run as old_run
    try:
        assert old_run._RESOLVED is eval_run._RESOLVED  # the resolved-policy cache
        assert old_run.run_one is eval_run.run_one
        # pickled by reference under the new path: a worker process resolves it there
        assert eval_run.run_one.__module__ == "baselines.evaluate.run"
        assert pickle.loads(pickle.dumps(old_run.run_one)) is eval_run.run_one
    finally:
        _forget("baselines.eval_run")


def test_train_ppo_reads_through_to_the_training_and_the_command():
    import agents.train as command
    import agents.train.run as run

    _forget("agents.train_ppo")
    try:
        with pytest.warns(DeprecationWarning, match=r"agents\.train_ppo is deprecated .*0\.4"):
            old = importlib.import_module("agents.train_ppo")
        for name, value in vars(run).items():
            if not name.startswith("__"):
                assert getattr(old, name) is value, name  # private ones too
        assert old.main is command.main and old.build_parser is command.build_parser
        assert {"train", "load_config", "TrainConfig", "main", "build_parser"} <= set(old.__all__)
        with pytest.raises(AttributeError, match="no_such_name"):
            old.no_such_name  # noqa: B018
    finally:
        _forget("agents.train_ppo")


@pytest.mark.parametrize(
    "old", ["agents.search_law", "agents.credit_diagnostics", "agents.train_ppo"]
)
def test_python_m_of_an_old_command_path_still_runs_it(old, monkeypatch, capsys):
    _forget(old)
    monkeypatch.setattr(sys, "argv", [old, "--help"])
    with pytest.warns(DeprecationWarning, match=rf"python -m {re.escape(old)} is deprecated"):
        with pytest.raises(SystemExit) as stop:
            runpy.run_module(old, run_name="__main__")
    assert stop.value.code == 0 and "usage:" in capsys.readouterr().out


@pytest.mark.parametrize("package", WORKFLOWS)
def test_python_m_runs_each_workflow(package, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", [package, "--help"])
    with pytest.raises(SystemExit) as stop:
        runpy.run_module(package, run_name="__main__")
    assert stop.value.code == 0 and "usage: flockenv " in capsys.readouterr().out


def test_every_new_module_imports_without_a_deprecation_warning():
    # A fresh interpreter: in this one the modules may be imported already. Only the
    # aliases' own warning is an error (another library's deprecation is not ours).
    code = (
        "import importlib, sys, warnings\n"
        "warnings.simplefilter('error', DeprecationWarning)\n"
        "warnings.filterwarnings('default', category=DeprecationWarning,"
        " module=r'(?!agents|baselines|flockenv)')\n"
        "for name in sys.argv[1:]:\n"
        "    importlib.import_module(name)\n"
        f"old = sorted(m for m in sys.modules if m in {sorted(OLD)!r})\n"
        "assert not old, old\n"
    )
    names = _new_modules()
    assert "agents.train.run" in names and "baselines.evaluate" in names
    done = subprocess.run(
        [sys.executable, "-c", code, *names], cwd=ROOT, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


def test_nothing_in_the_project_imports_an_old_path():
    # Static, so function-level imports count too (as in tests/test_layers.py).
    this = Path(__file__).resolve()
    bad = []
    for folder in ("agents", "baselines", "flockenv", "benchmarks", "tests", "docs/_ext"):
        for path in (ROOT / folder).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            if ".".join(rel.parts) in OLD or path.resolve() == this:
                continue
            for node in ast.walk(ast.parse(path.read_text())):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
                bad += [f"{rel}: {n}" for n in names if n in OLD]
    from flockenv.cli import DELEGATED

    bad += [f"flockenv.cli.DELEGATED: {m}" for m in DELEGATED.values() if m in OLD]
    assert bad == []
