"""The lock-step drivers use the env's documented interface, never its private attributes.

``flockenv.env.batch`` (and the SB3 adapter and the rollout that drive it) reach
:class:`~flockenv.env.flock.FlockParallelEnv` through ``env.episode``,
``step_constants``, ``share_speed_averages``, ``refresh_xi`` and ``end_episode``
(module doc of :mod:`flockenv.env.flock`, "Driving many envs in lock step"). The
static check below reads the drivers' sources, so that a new ``env._something``
fails here instead of silently coupling them to the env's internals again; the
other tests pin what the interface does.
"""

from __future__ import annotations

import ast
import math
import pickle
from pathlib import Path

import numpy as np
import pytest

from flockenv.env.flock import EpisodeState, FlockParallelEnv, StepConstants

ROOT = Path(__file__).resolve().parents[2]
DRIVERS = ("flockenv/env/batch.py", "flockenv/wrappers/sb3.py", "flockenv/rollout.py")
#: A receiver that is the lock-step batch (``BatchSimulation``), whose own private
#: arrays (``_v0``, ...) batch.py reads: names it shares with the env are not the env's.
BATCH_RECEIVERS = ("batch",)


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _class_privates(path: str, cls: str) -> set[str]:
    """Single-underscore names ``cls`` sets or reads on ``self``, or defines, in ``path``."""
    tree = ast.parse((ROOT / path).read_text())
    (node,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls]
    names = set()
    for n in ast.walk(node):
        if (
            isinstance(n, ast.Attribute)
            and isinstance(n.value, ast.Name)
            and n.value.id == "self"
            and _private(n.attr)
        ):
            names.add(n.attr)
    for n in node.body:  # methods and class attributes
        if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef) and _private(n.name):
            names.add(n.name)
        targets = n.targets if isinstance(n, ast.Assign) else [getattr(n, "target", None)]
        for t in targets:
            if isinstance(t, ast.Name) and _private(t.id):
                names.add(t.id)
    return names


ENV_PRIVATES = _class_privates("flockenv/env/flock.py", "FlockParallelEnv")
BATCH_PRIVATES = _class_privates("flockenv/sim/batch.py", "BatchSimulation")


def _last_name(node: ast.expr) -> str | None:
    # ``batch`` for ``batch``, ``self.batch``, ``physics.batch``: the receiver's name.
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return node.attr
    return None


def env_private_uses(source: str) -> list[tuple[int, str]]:
    """``(line, text)`` of every read or write of an env private attribute in ``source``.

    The rule: ``X._name`` with ``_name`` a private attribute or method of
    ``FlockParallelEnv`` and ``X`` anything but ``self`` or ``cls`` (the drivers' own
    classes keep their own privates), except a name the batch's ``BatchSimulation``
    also has read on the batch itself; and ``getattr``/``setattr``/``hasattr``/
    ``delattr``/``vars(X)[...]``/``X.__dict__[...]`` with such a name as a string.
    """
    found = []
    for n in ast.walk(ast.parse(source)):
        name = None
        if isinstance(n, ast.Attribute) and n.attr in ENV_PRIVATES:
            receiver = _last_name(n.value)
            if isinstance(n.value, ast.Name) and receiver in ("self", "cls"):
                continue
            if receiver in BATCH_RECEIVERS and n.attr in BATCH_PRIVATES:
                continue
            name = n.attr
        elif (
            isinstance(n, ast.Call)
            and isinstance(n.func, ast.Name)
            and n.func.id in ("getattr", "setattr", "hasattr", "delattr")
            and len(n.args) >= 2
            and isinstance(n.args[1], ast.Constant)
            and n.args[1].value in ENV_PRIVATES
        ):
            name = n.args[1].value
        elif (
            isinstance(n, ast.Subscript)
            and isinstance(n.slice, ast.Constant)
            and n.slice.value in ENV_PRIVATES
            and (
                (isinstance(n.value, ast.Attribute) and n.value.attr == "__dict__")
                or (
                    isinstance(n.value, ast.Call)
                    and isinstance(n.value.func, ast.Name)
                    and n.value.func.id == "vars"
                )
            )
        ):
            name = n.slice.value
        if name is not None:
            found.append((n.lineno, ast.unparse(n)))
    return sorted(found)


def test_the_rule_knows_the_env_privates():
    # A collector that found nothing would pass every driver: pin a few names.
    assert {"_speed_avg", "_avg_rate", "_features", "_v0_bar", "_refresh_xi"} <= ENV_PRIVATES
    assert {"_lo", "_hi", "_unstable_reason", "_last_individual"} <= ENV_PRIVATES
    assert "_v0" in ENV_PRIVATES and "_v0" in BATCH_PRIVATES  # the one shared name


def test_the_rule_flags_env_privates_and_spares_the_drivers_own():
    source = """
env._speed_avg = x
y = envs[b]._avg_rate
self.envs[0]._refresh_xi()
getattr(env, "_v0_bar", 1.0)
env.__dict__["_lo"]
vars(env)["_hi"]
self._speed_avg = z
physics._views
batch._v0
self.physics.batch._v0
env.episode.cycle
"""
    found = [text for _, text in env_private_uses(source)]
    assert found == [
        "env._speed_avg",
        "envs[b]._avg_rate",
        "self.envs[0]._refresh_xi",
        "getattr(env, '_v0_bar', 1.0)",
        "env.__dict__['_lo']",
        "vars(env)['_hi']",
    ]


@pytest.mark.parametrize("path", DRIVERS)
def test_drivers_use_no_env_private_attribute(path):
    uses = env_private_uses((ROOT / path).read_text())
    assert uses == [], f"{path} reaches into FlockParallelEnv: {uses}"


# ------------------------------------------------------------- the interface
def _env(**kw) -> FlockParallelEnv:
    return FlockParallelEnv(L=3, max_cycles=6, corr_every=2, **kw)


def test_episode_is_one_object_that_the_steps_update_in_place():
    env = _env()
    ep = env.episode
    assert isinstance(ep, EpisodeState) and ep.done and ep.cycle == 0
    _, info = env.reset_array(seed=1)
    assert env.episode is ep and not ep.done
    assert (ep.xi, ep.xi_lower, ep.xi_age) == (info["xi"], info["xi_lower_bound"], 0)
    for k in range(1, 7):
        _, _, term, trunc, info = env.step_array(np.zeros(env.n_birds))
        assert env.episode is ep
        assert (ep.cycle, ep.xi_age) == (info["cycle"], info["xi_age"]) == (k, k % 2)
        assert (ep.xi, ep.xi_lower) == (info["xi"], info["xi_lower_bound"])
        assert type(ep.cycle) is int and type(ep.xi) is float and type(ep.xi_lower) is bool
    assert trunc and not term and ep.done and env.agents == []
    env.reset_array(seed=2)
    assert env.episode is ep and (ep.cycle, ep.done) == (0, False)


def test_episode_survives_pickling():
    env = _env()
    env.reset_array(seed=3)
    for _ in range(3):
        env.step_array(np.zeros(env.n_birds))
    clone = pickle.loads(pickle.dumps(env))
    a, b = env.episode, clone.episode
    assert b is not a
    assert (a.cycle, a.done, a.xi, a.xi_lower, a.xi_age) == (
        b.cycle,
        b.done,
        b.xi,
        b.xi_lower,
        b.xi_age,
    )
    assert repr(a) == repr(b)


def test_step_constants():
    env = _env(v0_spread=0.2, drift_tau=5.0)
    k = env.step_constants()
    assert isinstance(k, StepConstants)
    assert k.v0_bar == 1.0  # before the first reset
    assert k.obs_low.dtype == k.obs_high.dtype == np.float64
    assert np.array_equal(k.obs_low, env.layout.low) and np.array_equal(k.obs_high, env.layout.high)
    c = env.config
    assert k.avg_rate == -math.expm1(-(c.substeps * c.dt) / c.drift_tau)
    assert k.feature_r2 == pytest.approx(c.r_c**2)
    env.reset_array(seed=4)
    assert env.step_constants().v0_bar == float(np.mean(env.sim.v0))
    plain = FlockParallelEnv(L=3, features=("time",))
    k = plain.step_constants()
    assert k.feature_r2 is None and k.avg_rate == 1.0


def test_share_speed_averages_aliases_until_released():
    env = _env(drift_tau=5.0)
    env.reset_array(seed=5)
    ref = _env(drift_tau=5.0)
    ref.reset_array(seed=5)
    flat = np.full(env.n_birds + 2, -1.0)
    view = flat[1:-1]
    env.share_speed_averages(view)
    assert flat[0] == flat[-1] == -1.0
    for _ in range(3):
        _, _, _, _, info = env.step_array(np.full(env.n_birds, 0.1))
        _, _, _, _, info_ref = ref.step_array(np.full(env.n_birds, 0.1))
        assert info == info_ref  # the env runs on the shared buffer as on its own
    assert float(view.mean()) == info["drift_speed"]
    env.reset_array(seed=6)  # a reset refills the buffer in place
    assert np.allclose(view, np.linalg.norm(env.sim.vel, axis=1), rtol=1e-12, atol=0)
    env.share_speed_averages(None)
    kept = view.copy()
    env.step_array(np.full(env.n_birds, 0.1))
    assert np.array_equal(view, kept)  # released: the env has storage of its own
    for bad in (np.zeros(env.n_birds + 1), np.zeros(env.n_birds, np.float32), [0.0] * 27):
        with pytest.raises(ValueError, match="share_speed_averages"):
            env.share_speed_averages(bad)


def test_refresh_xi_and_end_episode():
    env = _env()
    env.reset_array(seed=7)
    env.step_array(np.zeros(env.n_birds))
    ep = env.episode
    assert ep.xi_age == 1
    env.refresh_xi()
    assert ep.xi_age == 0
    env.end_episode("speed blew up")
    assert ep.done and env.agents == []
    with pytest.raises(RuntimeError, match="no episode is running"):
        env.step_array(np.zeros(env.n_birds))
    env.reset_array(seed=8)
    env.end_episode()  # a truncation: no reason
    assert ep.done and env.agents == []
