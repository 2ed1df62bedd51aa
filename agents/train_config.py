"""Deprecated alias of :mod:`agents.train.config` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
"""

import sys
import warnings

import agents.train.config as _moved

warnings.warn(
    "agents.train_config is deprecated and will be removed in 0.4: import agents.train.config",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
