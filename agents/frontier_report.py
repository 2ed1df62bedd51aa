"""Deprecated alias of :mod:`agents.frontier.report` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.frontier.report as _moved

warnings.warn(
    "agents.frontier_report is deprecated and will be removed in 0.4: "
    "import agents.frontier.report",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
