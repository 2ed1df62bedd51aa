"""Deprecated alias of :mod:`baselines.evaluate.config` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import baselines.evaluate.config as _moved

warnings.warn(
    "baselines.eval_config is deprecated and will be removed in 0.4: "
    "import baselines.evaluate.config",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
