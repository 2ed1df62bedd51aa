"""Baseline speed controllers (the paper's laws as env policies) and their evaluation.

``from baselines import LinearController, MarginalController, QuarticController, ZeroController``;
build them for the env they drive: ``make_controller({"name": "linear", "g": 0.1}, env=env)``
or ``LinearController.for_env(env, g=0.1)`` (the default ``v0 = 1`` is ``flock_v0``'s;
``flock_v1`` has ``v0 = 0.1``), and ``check_controller(controller, env)`` refuses a mismatch.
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
    SpeedController,
    ZeroController,
    check_controller,
    env_v0,
    make_controller,
)

__all__ = [
    "CONTROLLERS",
    "LinearController",
    "MarginalController",
    "Policy",
    "QuarticController",
    "SpeedController",
    "ZeroController",
    "check_controller",
    "env_v0",
    "make_controller",
]


#: Marks this package as flockenv's (``flockenv.cli`` checks it: the name is generic).
FLOCKENV_PACKAGE = True
