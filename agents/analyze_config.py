"""Deprecated alias of :mod:`agents.analyze.config` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.analyze.config as _moved

warnings.warn(
    "agents.analyze_config is deprecated and will be removed in 0.4: import agents.analyze.config",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
