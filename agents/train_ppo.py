"""Deprecated alias of :mod:`agents.train.run` and :mod:`agents.train` (removed in 0.4).

The training moved to :mod:`agents.train.run`, the command line (``build_parser``,
``main``) to :mod:`agents.train`. Importing this module warns (``DeprecationWarning``);
every name of the old module still reads through it (private ones too, looked up in
the new modules when asked for). ``python -m agents.train_ppo`` still runs the command,
with the warning.
"""

import warnings
from types import ModuleType
from typing import Any

import agents.train as _command
import agents.train.run as _run

#: Where a name of the old module lives now: the training first, then the command.
_HOMES = (_run, _command)

__all__ = sorted(
    {n for n, v in vars(_run).items() if n[0] != "_" and not isinstance(v, ModuleType)}
    - {"annotations"}
    | {"build_parser", "main"}
)


def __getattr__(name: str) -> Any:
    for home in _HOMES:
        if hasattr(home, name):
            return getattr(home, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if __name__ == "__main__":
    warnings.warn(
        "python -m agents.train_ppo is deprecated and will be removed in 0.4: "
        "run python -m agents.train",
        DeprecationWarning,
        stacklevel=1,
    )
    raise SystemExit(_command.main())
warnings.warn(
    "agents.train_ppo is deprecated and will be removed in 0.4: import agents.train.run "
    "(the training) or agents.train (build_parser, main)",
    DeprecationWarning,
    stacklevel=2,
)
