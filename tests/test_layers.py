"""The import graph points one way: base <- sim <- observables <- env <- ... <- agents <- CLI.

Every ``import`` in the project's packages (module level or inside a function) is an
edge, and so is an ``importlib.import_module`` of a literal name; an edge may go to a
lower layer or stay inside its own group, and the graph has no cycle. Parsed
statically, so nothing is imported. ``flockenv.cli`` is the top of the stack: the one
module of the ``flockenv`` package that imports ``baselines`` and ``agents`` (its
commands), each with a plain ``import`` the graph sees.
"""

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("flockenv", "baselines", "agents")

#: (module prefix, group, rank), most specific prefix first.
LAYERS = (
    ("flockenv.config", "base", 0),
    ("flockenv.provenance", "base", 0),
    ("flockenv.io", "base", 0),
    ("flockenv.parallel", "base", 0),
    ("flockenv.cache", "base", 0),  # reads cache files; its command lists and clears them
    ("flockenv._jit_cache", "base", 0),
    ("flockenv.sim", "sim", 1),
    ("flockenv.observables", "observables", 2),
    ("flockenv.theory", "theory", 2.5),  # pure theory over the observables (eq. 17 code path)
    ("flockenv.simulate", "simulate", 3),
    ("flockenv.env", "env", 3),
    ("flockenv.flock_v0", "env", 3),
    ("flockenv.flock_v1", "env", 3),
    ("flockenv.flock_v2", "env", 3),
    ("flockenv.rollout", "rollout", 4),
    ("flockenv.wrappers", "wrappers", 5),
    ("flockenv.sweep", "sweep", 4),
    ("flockenv.paper", "paper", 5),
    ("baselines", "baselines", 6),
    ("agents", "agents", 7),
    ("flockenv.cli", "cli", 8),  # the top: it dispatches to every command
    ("flockenv.__main__", "cli", 8),  # `python -m flockenv`: flockenv.cli's main
    # The package facade (lazy env exports) sits above what it exports, below the lab.
    ("flockenv", "facade", 5.5),
)

#: The modules of the ``flockenv`` package allowed an edge into ``baselines``/``agents``.
TOP = {"flockenv.cli"}


def _modules():
    mods = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = path
    return mods


def _resolve(name, mods):
    while name and name not in mods:
        name = name.rpartition(".")[0]
    return name or None


def _graph():
    mods = _modules()
    edges = {}
    for mod, path in mods.items():
        out = set()
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [f"{node.module}.{a.name}" for a in node.names]
            elif _is_literal_import_module(node):
                names = [node.args[0].value]
            for name in names:
                target = _resolve(name, mods)
                if target and target != mod:
                    out.add(target)
        edges[mod] = out
    return edges


def _is_literal_import_module(node):
    """``importlib.import_module("a.b")`` (or ``import_module("a.b")``): a named edge."""
    if not (isinstance(node, ast.Call) and node.args):
        return False
    func = node.func
    name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    arg = node.args[0]
    return name == "import_module" and isinstance(arg, ast.Constant) and isinstance(arg.value, str)


def _layer(mod):
    for prefix, group, rank in LAYERS:
        if mod == prefix or mod.startswith(prefix + "."):
            return group, rank
    raise AssertionError(f"{mod}: no layer assigned (add it to LAYERS)")


def test_every_import_points_down_or_stays_in_its_group():
    upward = []
    for mod, targets in _graph().items():
        group, rank = _layer(mod)
        for t in targets:
            g, r = _layer(t)
            if g != group and r >= rank:
                upward.append(f"{mod} ({group}) -> {t} ({g})")
    assert upward == []


def test_the_import_graph_has_no_cycle():
    edges = _graph()
    state = {}
    cycles = []

    def visit(m, stack):
        state[m] = "open"
        for t in sorted(edges[m]):
            if state.get(t) == "open":
                cycles.append(" -> ".join([*stack[stack.index(t) :], t]))
            elif t not in state:
                visit(t, [*stack, t])
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m, [m])
    assert cycles == []


def test_the_core_imports_only_the_standard_library_numpy_numba_and_the_base_layer():
    allowed = {"numpy", "numba"} | set(sys.stdlib_module_names)
    bad = []
    for path in (ROOT / "flockenv" / "sim").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            for name in names:
                top = name.split(".")[0]
                if top == "flockenv":
                    if _layer(name)[0] not in ("sim", "base"):
                        bad.append(f"{path.name}: {name}")
                elif top not in allowed:
                    bad.append(f"{path.name}: {name}")
    assert bad == []


def test_only_the_cli_imports_the_lab_from_the_library():
    # flockenv never depends on baselines/agents, except its command dispatcher.
    lab = ("baselines", "agents")
    upward = {
        mod
        for mod, targets in _graph().items()
        if mod.split(".")[0] == "flockenv" and any(t.split(".")[0] in lab for t in targets)
    }
    assert upward == TOP


def test_the_graph_sees_every_command_of_the_cli():
    # Each delegated command is a plain import of flockenv.cli, not a string the graph
    # cannot read (the commands' table still names them, for the docs).
    from flockenv.cli import DELEGATED

    missing = set(DELEGATED.values()) - _graph()["flockenv.cli"]
    assert missing == set()


def test_a_literal_import_module_is_an_edge():
    tree = ast.parse("import importlib\nimportlib.import_module('agents.laws')\nf(x)")
    calls = [n for n in ast.walk(tree) if _is_literal_import_module(n)]
    assert [c.args[0].value for c in calls] == ["agents.laws"]
    assert not _is_literal_import_module(ast.parse("importlib.import_module(name)").body[0].value)
