"""Baseline speed controllers (the paper's laws as env policies) and their evaluation.

``from baselines import LinearController, MarginalController, QuarticController, ZeroController``;
``python -m baselines.evaluate configs/eval/baselines.yaml`` ranks them.
The package is importable from the repository root (``pythonpath = ["."]`` for
pytest, and it is packaged by ``pyproject.toml``).
"""

from baselines.controllers import (
    CONTROLLERS,
    LinearController,
    MarginalController,
    Policy,
    QuarticController,
    ZeroController,
    make_controller,
)

__all__ = [
    "CONTROLLERS",
    "LinearController",
    "MarginalController",
    "Policy",
    "QuarticController",
    "ZeroController",
    "make_controller",
]


#: Marks this package as flockenv's (``flockenv.cli`` checks it: the name is generic).
FLOCKENV_PACKAGE = True
