"""Deprecated alias of :mod:`agents.search.eval` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.search.eval as _moved

warnings.warn(
    "agents.search_eval is deprecated and will be removed in 0.4: import agents.search.eval",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
