"""flockenv: 3D self-propelled-particle flocks with speed control, for physics and RL.

``import flockenv.sim`` (the engine) never loads gymnasium or pettingzoo; the env
names below are imported lazily on first use.
"""

from flockenv._jit_cache import purge_stale_caches

# Before any kernel runs: drop cached kernels compiled from other kernel sources.
purge_stale_caches()

from flockenv.provenance import __version__  # noqa: E402

_ENV_NAMES = ("flock_v0", "flock_v1", "flock_v2", "parallel_env", "raw_env", "register_envs")
__all__ = ["__version__", *_ENV_NAMES]


def __getattr__(name: str):
    """Lazy access to the env layer (PEP 562)."""
    if name in _ENV_NAMES:
        import importlib

        v0 = importlib.import_module("flockenv.flock_v0")
        from flockenv.env.gym_env import register_envs

        if name in ("flock_v1", "flock_v2"):
            return importlib.import_module(f"flockenv.{name}")
        return {
            "flock_v0": v0,
            "parallel_env": v0.parallel_env,
            "raw_env": v0.raw_env,
            "register_envs": register_envs,
        }[name]
    raise AttributeError(f"module 'flockenv' has no attribute {name!r}")
