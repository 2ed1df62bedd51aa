"""Every ``>>>`` example in the library docstrings is run (unrun examples go stale)."""

import doctest
import importlib
import pkgutil

import pytest

import flockenv

MODULES = sorted(
    m.name
    for m in pkgutil.walk_packages(flockenv.__path__, prefix="flockenv.")
    if not m.name.endswith("__main__")
)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
