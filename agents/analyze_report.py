"""Deprecated alias of :mod:`agents.analyze.report` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.analyze.report as _moved

warnings.warn(
    "agents.analyze_report is deprecated and will be removed in 0.4: import agents.analyze.report",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
