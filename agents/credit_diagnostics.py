"""Deprecated alias of :mod:`agents.diagnostics.credit` (removed in 0.4).

Importing it warns (``DeprecationWarning``) and gives the new module itself: both names
are one module object, private names and state included.
``python -m agents.credit_diagnostics`` still runs the command, with the warning.
"""

import sys
import warnings

import agents.diagnostics.credit as _moved

if __name__ == "__main__":
    warnings.warn(
        "python -m agents.credit_diagnostics is deprecated and will be removed in 0.4: "
        "run python -m agents.diagnostics.credit",
        DeprecationWarning,
        stacklevel=1,
    )
    raise SystemExit(_moved.main())
warnings.warn(
    "agents.credit_diagnostics is deprecated and will be removed in 0.4: "
    "import agents.diagnostics.credit",
    DeprecationWarning,
    stacklevel=2,
)
sys.modules[__name__] = _moved
