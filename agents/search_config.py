"""Deprecated alias of :mod:`agents.search.config` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.search.config as _moved

warnings.warn(
    "agents.search_config is deprecated and will be removed in 0.4: import agents.search.config",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
