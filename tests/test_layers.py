"""The import graph points one way: base <- sim <- observables <- env <- ... <- agents <- CLI.

Every ``import`` in the project's packages (module level or inside a function) is an
edge; an edge may go to a lower layer or stay inside its own group, and the graph has
no cycle. Parsed statically, so nothing is imported.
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
    ("flockenv.cli", "cli", 8),
    ("flockenv.__main__", "cli", 8),
    ("flockenv", "cli", 8),  # the package facade (lazy env exports) sits on top
)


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
            for name in names:
                target = _resolve(name, mods)
                if target and target != mod:
                    out.add(target)
        edges[mod] = out
    return edges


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
