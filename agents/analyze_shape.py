"""Deprecated alias of :mod:`agents.analyze.shape` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.analyze.shape as _moved

warnings.warn(
    "agents.analyze_shape is deprecated and will be removed in 0.4: import agents.analyze.shape",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
