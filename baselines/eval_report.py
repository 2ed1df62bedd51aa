"""Deprecated alias of :mod:`baselines.evaluate.report` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import baselines.evaluate.report as _moved

warnings.warn(
    "baselines.eval_report is deprecated and will be removed in 0.4: "
    "import baselines.evaluate.report",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
