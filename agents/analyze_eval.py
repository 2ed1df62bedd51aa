"""Deprecated alias of :mod:`agents.analyze.eval` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.analyze.eval as _moved

warnings.warn(
    "agents.analyze_eval is deprecated and will be removed in 0.4: import agents.analyze.eval",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
