"""Deprecated alias of :mod:`agents.search` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
``python -m agents.search_law`` still runs the command, with the warning.
"""

import sys
import warnings

import agents.search as _moved

if __name__ == "__main__":
    warnings.warn(
        "python -m agents.search_law is deprecated and will be removed in 0.4: "
        "run python -m agents.search",
        DeprecationWarning,
        stacklevel=1,
    )
    raise SystemExit(_moved.main())
warnings.warn(
    "agents.search_law is deprecated and will be removed in 0.4: import agents.search",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
