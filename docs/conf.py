"""Sphinx configuration of the flockenv documentation site (``make docs``).

Stack: Sphinx + the furo theme + MyST (Markdown pages), the stack of the Farama
projects (Gymnasium, PettingZoo). Chosen over MkDocs/mkdocstrings because the project's
docstrings are reST-flavoured Google style -- ``:func:``/``:data:``/``:mod:`` roles,
````literals````, ``.. math::`` blocks and simple reST tables (the environment page in
:mod:`flockenv.env.flock`) -- which Sphinx autodoc + napoleon render natively.

The pages are Markdown (MyST); the API and environment pages pull the docstrings in with
``{eval-rst}`` + ``automodule``; the CLI reference is generated from the commands'
argparse parsers (sphinx-argparse; ``docs/_ext/cli_parsers.py`` hands it each parser).

Build: ``make docs`` = ``sphinx-build -W --keep-going -E -b html docs docs/_build/html``:
every warning is an error, and MyST reports broken relative links between pages (the
internal link check). Unresolved Python cross-references are not errors (``nitpicky``
is off: the build reaches no network, so there is no intersphinx for numpy, gymnasium or
the standard library); ``make docs NITPICK=-n`` lists them (``nitpick_ignore`` below
already drops the outside projects' ones).
"""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
sys.path.insert(0, str(ROOT))  # the packages, from this checkout
sys.path.insert(0, str(DOCS / "_ext"))  # cli_parsers

from flockenv.provenance import __version__  # noqa: E402

project = "flockenv"
author = "flockenv contributors"
copyright = "flockenv contributors, MIT License"  # noqa: A001 - Sphinx's name
release = __version__
version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.viewcode",
    "sphinx.ext.mathjax",
    "myst_parser",
    "sphinxarg.ext",
]

source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
root_doc = "index"
exclude_patterns = [
    "_build",
    "_ext",
    # A study's generated results (CSV/JSON/PNG and the reports written next to them) and
    # its configs: linked to or shown as images from its page, not pages of their own.
    "studies/*/figures/**",
    "studies/*/configs/**",
    "Thumbs.db",
    ".DS_Store",
]

# -- MyST ---------------------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "dollarmath", "amsmath", "deflist"]
# `[text](page.md#a-heading)` links between pages resolve to the heading's anchor.
myst_heading_anchors = 4

# -- autodoc / napoleon ---------------------------------------------------------------
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
# "Attributes:" sections as fields of the class, not a second description of each
# dataclass field (autodoc documents the fields themselves).
napoleon_use_ivar = True
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
# Stable-Baselines3 (the `train` extra, with torch) is the base of flockenv.wrappers:
# mocked so that the docs extra alone builds the site, with the same output everywhere.
autodoc_mock_imports = ["stable_baselines3"]

# -- nitpicky: the references to outside projects (no intersphinx: no network) ----------
nitpicky = False  # `make docs NITPICK=-n` turns it on (module docstring)
nitpick_ignore_regex = [
    # numpy / numba / gymnasium / pettingzoo / SB3 / yaml types named in signatures.
    (r"py:.*", r"(np|numpy|numba|gymnasium|pettingzoo|stable_baselines3|yaml)(\..*)?"),
    # The standard library's types in signatures (Python's inventory needs the network).
    (r"py:.*", r"(collections\.abc|pathlib|argparse|typing|os|concurrent\.futures)\..*"),
    (r"py:class", r"Path"),  # pathlib.Path, written short in a signature
]
# Private names that docstrings point the reader to (not documented on the site).
nitpick_ignore = [
    ("py:mod", "flockenv._jit_cache"),
    ("py:func", "_euler"),
    ("py:func", "_verlet_all_pairs"),
    ("py:func", "_params_of"),
    ("py:class", "baselines.controllers._C"),
]


def _canonical(importlib, dotted: str) -> str | None:
    """``module.Name[.attr]`` of the object that ``dotted`` names, where it is defined."""
    parts = dotted.split(".")
    for k in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:k]))
        except ImportError:
            continue
        rest = parts[k:]
        try:
            owner = getattr(obj, rest[0])
        except AttributeError:
            return None
        home = getattr(owner, "__module__", None)
        qual = getattr(owner, "__qualname__", None)
        if not home or not isinstance(qual, str):
            return None
        return ".".join([home, qual, *rest[1:]])
    return None


def _resolve_reexport(app, env, node, contnode):
    """Resolve ``flockenv.sim.Simulation`` to where it is documented (its module).

    The packages re-export their public names (``from flockenv.sim import Simulation``)
    and the docstrings and signatures refer to them so; the API pages document each
    name once, in the module that defines it.
    """
    if node.get("refdomain") != "py":
        return None
    import importlib

    target = node["reftarget"]
    context = node.get("py:module")
    domain = env.get_domain("py")
    # The name as written, then relative to the module the reference is made from.
    cls = node.get("py:class")
    candidates = [target]
    if context:
        candidates += [f"{context}.{cls}.{target}"] if cls else []
        candidates += [f"{context}.{target}"]
    for candidate in candidates:
        canonical = _canonical(importlib, candidate)
        if canonical is None or canonical == target:
            continue
        for typ in ("class", "function", "data", "exception", "method", "attribute"):
            hit = domain.resolve_xref(
                env, node["refdoc"], app.builder, typ, canonical, node, contnode
            )
            if hit is not None:
                return hit
    return None


#: Modules whose docstring is a page of its own (the environment pages): shown there, and
#: on the API pages replaced by a link to it (their sections would be labelled twice).
MODULE_PAGES = {
    "flockenv.env.flock": "envs/flock_v0",
    "flockenv.flock_v0": "envs/flock_v0",
    "flockenv.flock_v1": "envs/flock_v1",
    "flockenv.flock_v2": "envs/flock_v2",
}
_ORIGINAL: dict[tuple[str, str], list[str]] = {}


def _keep_attribute_docstring(app, what, name, obj, options, lines):
    """Before napoleon: remember the docstring of a data/attribute/property."""
    if what in ("attribute", "data", "property"):
        _ORIGINAL[(what, name)] = list(lines)


def _restore_attribute_docstring(app, what, name, obj, options, lines):
    """After napoleon: undo its Google "type: description" reading of attributes.

    Napoleon reads ``#: Mean neighbour count: the ...`` as a type ("Mean neighbour
    count") and a description; the project annotates its attributes' types and writes
    plain sentences in their docstrings, so the docstring is kept as written.
    """
    original = _ORIGINAL.pop((what, name), None)
    if original is not None:
        lines[:] = original


def _module_page(app, what, name, obj, options, lines):
    """On the API pages, a link to the page of a module whose docstring is one."""
    page = MODULE_PAGES.get(name)
    if what == "module" and page and app.env.docname != page:
        lines[:] = [f"The module's docstring is the page :doc:`/{page}`.", ""]


def setup(app):
    """Register the resolver of re-exported names and the docstring hooks."""
    app.connect("missing-reference", _resolve_reexport)
    app.connect("autodoc-process-docstring", _keep_attribute_docstring, priority=100)
    app.connect("autodoc-process-docstring", _restore_attribute_docstring, priority=900)
    app.connect("autodoc-process-docstring", _module_page, priority=900)


# -- HTML -----------------------------------------------------------------------------
html_theme = "furo"
html_title = f"flockenv {release}"
html_static_path: list[str] = []
