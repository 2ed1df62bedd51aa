"""Deprecated alias of :mod:`agents.frontier.runs` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.frontier.runs as _moved

warnings.warn(
    "agents.frontier_run is deprecated and will be removed in 0.4: import agents.frontier.runs",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
