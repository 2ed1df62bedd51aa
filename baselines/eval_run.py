"""Deprecated alias of :mod:`baselines.evaluate.run` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import baselines.evaluate.run as _moved

warnings.warn(
    "baselines.eval_run is deprecated and will be removed in 0.4: import baselines.evaluate.run",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
