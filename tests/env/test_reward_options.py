"""The reward options ``corr_norm``, ``drift_tau``, ``drift_power`` and the ``flock_v1`` task.

Every expected value is rebuilt here from its definition (infos, the simulation's
velocities, brute-force ``xi`` without bird ``i``), not read back from the code under
test: the defaults keep ``flock_v0``'s reward, the moving average follows its recursion,
``xi_ref`` is the massless reference of the box, and difference credit stays
``N [G(z) - G(z_-i)]`` under the new options.
"""

import math
import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test

import flockenv.theory
from flockenv import flock_v0, flock_v1
from flockenv.config import ConfigError
from flockenv.env import rewards as R
from flockenv.env.config import FLOCK_V1_DEFAULTS, LATE_DEFAULTS, FlockEnvConfig, task_defaults
from flockenv.observables.correlation import correlation_length, speed_correlation_counts
from flockenv.sim import SimConfig, Simulation
from flockenv.theory import field as _field


def _massless():
    """``massless_correlation_length``: the public name if it exists, else the module's."""
    try:
        from flockenv.theory import massless_correlation_length
    except ImportError:
        return _field.massless_correlation_length
    return massless_correlation_length


@pytest.fixture(autouse=True)
def _theory_exports_massless(monkeypatch):
    """``corr_norm="reference"`` imports it from :mod:`flockenv.theory` (export pending)."""
    if not hasattr(flockenv.theory, "massless_correlation_length"):
        monkeypatch.setattr(
            flockenv.theory,
            "massless_correlation_length",
            _field.massless_correlation_length,
            raising=False,
        )


def _speeds(vel):
    return np.sqrt(np.sum(np.asarray(vel) ** 2, axis=1))


def _xi_bruteforce(pos, vel, box, dr, frac):
    """Eq. (17) ``xi`` of these birds, the env's rules (exact C(r), ceil(frac n) pairs)."""
    n = pos.shape[0]
    edges, num, cnt = speed_correlation_counts(pos, vel, box, dr=dr, method="exact")
    C = np.full(num.shape, np.nan)
    np.divide(num, cnt, out=C, where=cnt > 0)
    xi, _ = correlation_length(0.5 * (edges[:-1] + edges[1:]), C, cnt, max(1, math.ceil(frac * n)))
    return float(xi) if np.isfinite(xi) else 0.0


def _pen(x, power):
    return x * x if power == 2 else abs(x)


# ------------------------------------------------------------ 1. defaults unchanged
def test_new_fields_default_to_flock_v0_and_are_not_serialised():
    cfg = FlockEnvConfig()
    assert (cfg.corr_norm, cfg.drift_tau, cfg.drift_power, cfg.credit) == ("L", 0.0, 2, "team")
    assert LATE_DEFAULTS == {"credit": "team", "corr_norm": "L", "drift_tau": 0.0, "drift_power": 2}
    d = cfg.to_dict()
    assert not set(LATE_DEFAULTS) & set(d)
    changed = {"credit": "difference", "corr_norm": "reference", "drift_tau": 5.0, "drift_power": 1}
    for key, val in changed.items():
        one = FlockEnvConfig(L=3, **{key: val}).to_dict()
        assert one[key] == val, key
        assert set(LATE_DEFAULTS) & set(one) == {key}, key
        assert FlockEnvConfig.from_dict(one) == FlockEnvConfig(L=3, **{key: val})
    every = FlockEnvConfig(L=3, **changed)
    assert {k: every.to_dict()[k] for k in changed} == changed
    assert FlockEnvConfig.from_dict(every.to_dict()) == every


def test_flock_v0_reward_is_xi_over_l_minus_squared_drift():
    env = flock_v0.parallel_env(L=3, T=0.05, corr_every=2, max_cycles=20, w_corr=1.5, w_drift=2.0)
    _, info = env.reset_array(seed=3)
    assert "xi_ref" not in info and "xi_ratio" not in info
    rng = np.random.default_rng(11)
    xis = []
    for _ in range(12):
        _, rew, _, _, info = env.step_array(rng.uniform(-0.5, 0.5, env.n_birds))
        s, xi = info["mean_speed"], info["xi"]
        want = 1.5 * xi / 3.0 - 2.0 * ((s - 1.0) / 1.0) ** 2
        assert rew.shape == (27,)
        np.testing.assert_allclose(rew, want, rtol=0, atol=1e-15)
        assert info["drift_speed"] == s
        assert abs(info["drift_penalty"] - (s - 1.0) ** 2) <= 1e-16
        assert info["xi_over_L"] == info["corr_term"] / 1.5
        xis.append(xi)
    assert max(xis) > 0.1  # the correlation term is exercised, not only the drift


# ------------------------------------------------------------ 2. moving average
@pytest.mark.parametrize("power", [1, 2])
def test_drift_speed_is_the_exponential_moving_average(power):
    tau, substeps, dt = 0.1, 2, 0.01
    env = flock_v0.parallel_env(
        box=(6, 3, 3),
        T=0.05,
        substeps=substeps,
        drift_tau=tau,
        drift_power=power,
        w_drift=2.0,
        corr_every=1000,
        max_cycles=40,
    )
    alpha = 1.0 - math.exp(-substeps * dt / tau)
    wrong_alpha = 1.0 - math.exp(-dt / tau)  # forgetting substeps: must be told apart
    _, info = env.reset_array(seed=4)
    avg = wrong = info["mean_speed"]
    assert info["drift_speed"] == avg  # initialised at the reset speeds
    rng = np.random.default_rng(5)
    lag, off = 0.0, 0.0
    for _ in range(20):
        _, rew, _, _, info = env.step_array(rng.uniform(-1.0, 1.0, env.n_birds))
        s = info["mean_speed"]
        avg = avg + alpha * (s - avg)
        wrong = wrong + wrong_alpha * (s - wrong)
        assert abs(info["drift_speed"] - avg) < 1e-12
        assert abs(info["drift_penalty"] - _pen((avg - 1.0) / 1.0, power)) < 1e-12
        assert info["drift_term"] == -2.0 * info["drift_penalty"]
        np.testing.assert_array_equal(rew, info["corr_term"] + info["drift_term"])
        lag = max(lag, abs(avg - s))
        off = max(off, abs(avg - wrong))
    # The average differs from the instantaneous speed and from a wrong rate.
    assert lag > 1e-4 and off > 1e-5


# ------------------------------------------------------------ 3. reference norm
def test_reference_norm_divides_xi_by_the_massless_reference():
    box, dr = (6, 3, 3), 0.3
    env = flock_v0.parallel_env(
        box=box, T=0.05, corr_norm="reference", corr_dr=dr, corr_every=2, w_corr=1.7, max_cycles=20
    )
    xi_ref = _massless()(box, dr=dr)
    assert xi_ref != _massless()(box, dr=0.25)  # corr_dr reaches the reference
    assert env.xi_norm == xi_ref
    _, info = env.reset_array(seed=6)
    rng = np.random.default_rng(7)
    xis = []
    for _ in range(10):
        _, rew, _, _, info = env.step_array(rng.uniform(-0.5, 0.5, env.n_birds))
        assert info["xi_ref"] == xi_ref
        assert info["xi_ratio"] == info["xi"] / xi_ref
        assert info["corr_term"] == 1.7 * info["xi_ratio"]
        assert info["xi_over_L"] == info["xi"] / 6.0  # still reported
        np.testing.assert_array_equal(rew, info["corr_term"] + info["drift_term"])
        xis.append(info["xi"])
    assert max(xis) > 0.1


# ------------------------------------------------------------ 4. difference credit
@pytest.mark.parametrize(
    ("geom", "power"),
    [pytest.param(dict(L=3), 1, id="N27-power1"), pytest.param(dict(box=(6, 3, 3)), 2, id="N54")],
)
def test_difference_credit_with_reference_norm_and_moving_average(geom, power):
    phys = dict(T=0.05, v0_spread=0.1, **geom)
    sim = Simulation(SimConfig(control="marginal", lam=0.1, **phys), seed=1)
    sim.step(200)  # a fluctuating, correlated start
    tau, w_corr, w_drift, every = 0.3, 1.3, 2.5, 2
    env = flock_v0.parallel_env(
        credit="difference",
        corr_method="exact",
        corr_norm="reference",
        corr_every=every,
        drift_tau=tau,
        drift_power=power,
        w_corr=w_corr,
        w_drift=w_drift,
        max_cycles=30,
        **phys,
    )
    n, box, c = env.n_birds, env.box, env.config
    xi_ref = _massless()(tuple(int(x) for x in box), dr=c.corr_dr)
    alpha = 1.0 - math.exp(-c.dt / tau)
    _, info = env.reset_array(seed=2, options={"state": sim.get_state()})
    v0 = np.array(env.sim.v0)
    assert np.ptp(v0) > 0  # the others' mean reference speed matters
    avg = _speeds(env.sim.vel)
    rng = np.random.default_rng(8)
    held = None
    ptp_corr = ptp_drift = 0.0
    for t in range(13):
        if t > 0:
            _, rew, _, _, info = env.step_array(rng.uniform(-0.5, 0.5, n))
            avg = avg + alpha * (_speeds(env.sim.vel) - avg)
            np.testing.assert_array_equal(rew, info["credit_corr"] + info["credit_drift"])
        # drift: the flock's and the counterfactuals' moving averages, by removal
        d = _pen((avg.mean() - v0.mean()) / v0.mean(), power)
        want_drift = np.empty(n)
        for i in range(n):
            o = np.delete(np.arange(n), i)
            d_i = _pen((avg[o].mean() - v0[o].mean()) / v0[o].mean(), power)
            want_drift[i] = -n * w_drift * (d - d_i)
        np.testing.assert_allclose(info["credit_drift"], want_drift, rtol=0, atol=1e-10)
        assert abs(info["drift_speed"] - avg.mean()) < 1e-12
        # correlation: refreshed every `every` steps from the state, held in between
        if t % every == 0:
            pos, vel = env.sim.pos, env.sim.vel
            xi = _xi_bruteforce(pos, vel, box, c.corr_dr, c.corr_min_pairs)
            keep = np.ones(n, dtype=bool)
            xi_loo = np.empty(n)
            for i in range(n):
                keep[i] = False
                xi_loo[i] = _xi_bruteforce(pos[keep], vel[keep], box, c.corr_dr, c.corr_min_pairs)
                keep[i] = True
            held = n * w_corr * (xi - xi_loo) / xi_ref
            assert abs(info["xi"] - xi) < 1e-10
        np.testing.assert_allclose(info["credit_corr"], held, rtol=0, atol=1e-10)
        assert info["xi_ref"] == xi_ref
        # the team terms are still G's
        assert abs(info["team_reward"] - (w_corr * info["xi"] / xi_ref - w_drift * d)) < 1e-12
        ptp_corr = max(ptp_corr, float(np.ptp(info["credit_corr"])))
        ptp_drift = max(ptp_drift, float(np.ptp(info["credit_drift"])))
    # The pure function agrees when given the env's averages.
    pure = R.difference_reward(env.sim.pos, env.sim.vel, v0, c, drift_speed=avg)
    np.testing.assert_allclose(info["credit_drift"], pure.drift, rtol=0, atol=1e-10)
    assert ptp_corr > 1e-3 and ptp_drift > 1e-6  # both terms are exercised


# ------------------------------------------------------------ 5. pickling
@pytest.mark.parametrize(
    "make",
    [
        pytest.param(
            lambda: flock_v0.parallel_env(box=(6, 3, 3), T=0.05, drift_tau=0.2, corr_every=3),
            id="v0-tau0.2",
        ),
        pytest.param(lambda: flock_v1.parallel_env(box=(6, 3, 3), corr_every=3), id="v1"),
    ],
)
def test_pickle_round_trip_keeps_the_moving_average(make):
    env = make()
    env.reset_array(seed=9)
    rng = np.random.default_rng(10)
    a_max = env.config.a_max
    for _ in range(7):
        _, _, _, _, info = env.step_array(rng.uniform(-a_max, a_max, env.n_birds))
    assert info["drift_speed"] != info["mean_speed"]
    twin = pickle.loads(pickle.dumps(env))
    assert type(twin) is type(env)
    for _ in range(8):
        act = rng.uniform(-a_max, a_max, env.n_birds)
        o1, r1, _, _, i1 = env.step_array(act)
        o2, r2, _, _, i2 = twin.step_array(act)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        assert i1["drift_speed"] == i2["drift_speed"]
        assert i1["drift_speed"] != i1["mean_speed"]


# ------------------------------------------------------------ 6. bad input
@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("drift_power", 3),
        ("drift_power", 0),
        ("drift_power", True),
        ("corr_norm", "xyz"),
        ("corr_norm", "l"),
        ("drift_tau", -1),
        ("drift_tau", float("nan")),
        ("drift_tau", float("inf")),
    ],
)
def test_bad_reward_options_name_the_field(field, value):
    with pytest.raises(ConfigError, match=rf"^{field}="):
        FlockEnvConfig(**{field: value})
    with pytest.raises(ConfigError, match=rf"^{field}="):
        flock_v1.parallel_env(box=(3, 3, 3), **{field: value})


def test_unknown_tasks_raise():
    with pytest.raises(ConfigError, match=r"task='flock_v9'.*flock_v0.*flock_v1"):
        task_defaults("flock_v9")
    assert task_defaults("flock_v0") == {}
    v1 = task_defaults("flock_v1")
    assert v1 == FLOCK_V1_DEFAULTS and v1 is not FLOCK_V1_DEFAULTS

    from baselines.evaluate.config import EvalConfig

    with pytest.raises(ConfigError, match="task='nope'"):
        EvalConfig(task="nope", controllers=({"name": "zero"},), sizes=(3,))
    ev = EvalConfig(task="flock_v1", controllers=({"name": "zero"},), sizes=(3,))
    cfg = ev.env_config(3, {"name": "zero"}, 0, 10)
    assert (cfg.corr_norm, cfg.drift_power, cfg.drift_tau, cfg.v0, cfg.N) == (
        "reference",
        1,
        50.0,
        0.1,
        27,
    )


# ------------------------------------------------------------ 7. flock_v1
V1_BY_HAND = {
    "v0": 0.1,
    "T": 5e-4,
    "box": (64, 4, 4),
    "a_max": 0.5,
    "corr_norm": "reference",
    "drift_tau": 50.0,
    "drift_power": 1,
    "w_corr": 1.0,
    "w_drift": 2.5,
    "corr_every": 100,
    "max_cycles": 20_000,
}


def test_flock_v1_defaults_and_overrides():
    assert FLOCK_V1_DEFAULTS == V1_BY_HAND
    env = flock_v1.parallel_env()
    assert isinstance(env, flock_v1.FlockV1ParallelEnv)
    assert env.metadata["name"] == "flock_v1"
    assert flock_v0.parallel_env(L=3).metadata["name"] == "flock_v0"  # v0 untouched
    for key, val in V1_BY_HAND.items():
        assert getattr(env.config, key) == val, key
    assert env.n_birds == 1024 and env.xi_norm == _massless()((64, 4, 4), dr=0.25)
    # the rest is flock_v0's
    v0_cfg = FlockEnvConfig()
    for key in ("dt", "J", "credit", "w_ind", "corr_dr", "substeps", "features"):
        assert getattr(env.config, key) == getattr(v0_cfg, key), key
    assert flock_v1.config() == env.config
    over = flock_v1.parallel_env(box=(3, 3, 3), drift_power=2, w_drift=1.0, v0=0.2)
    c = over.config
    assert (c.box, c.drift_power, c.w_drift, c.v0) == ((3, 3, 3), 2, 1.0, 0.2)
    assert (c.T, c.drift_tau, c.corr_norm, c.a_max) == (5e-4, 50.0, "reference", 0.5)
    # a complete config is used as it is; keywords still override it
    plain = FlockEnvConfig(L=3)
    assert flock_v1.FlockV1ParallelEnv(plain).config == plain
    assert flock_v1.FlockV1ParallelEnv(plain, w_drift=0.5).config == plain.replace(w_drift=0.5)
    assert flock_v1.env(box=(3, 3, 3)).metadata["name"] == "flock_v1"


def test_flock_v1_pickles_as_itself():
    env = flock_v1.parallel_env(box=(3, 3, 3), w_drift=1.5)
    twin = pickle.loads(pickle.dumps(env))
    assert type(twin) is flock_v1.FlockV1ParallelEnv
    assert twin.metadata["name"] == "flock_v1" and twin.config == env.config
    assert twin.config.w_drift == 1.5 and twin.config.corr_norm == "reference"


def test_flock_v1_parallel_api_test():
    env = flock_v1.parallel_env(box=(3, 3, 3), max_cycles=30)
    parallel_api_test(env, num_cycles=30)
    assert env.max_cycles == 30


def test_flock_v1_aec_api_test():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        api_test(flock_v1.env(box=(3, 3, 3), max_cycles=30), num_cycles=30)
    assert not [str(w.message) for w in caught if "pettingzoo" in str(w.filename)]


# ------------------------------------------------------------ 8. reward_formula
def test_reward_formula_text():
    assert R.reward_formula(FlockEnvConfig()) == "1 * xi/L - 3 * ((s - v0)/v0)^2"
    assert R.reward_formula(flock_v1.config()) == "1 * xi/xi_ref - 2.5 * |(s_avg[50] - v0)/v0|"
    assert (
        R.reward_formula(FlockEnvConfig(drift_tau=0.5, w_ind=0.25, w_corr=2.0))
        == "2 * xi/L - 3 * ((s_avg[0.5] - v0)/v0)^2 - 0.25 * ((v_i - v0_i)/v0_i)^2"
    )
    assert (
        R.reward_formula(FlockEnvConfig(drift_power=1, corr_norm="reference"))
        == "1 * xi/xi_ref - 3 * |(s - v0)/v0|"
    )


def test_drift_penalty_and_drift_credit_powers():
    assert R.drift_penalty(1.1, 1.0) == (1.1 - 1.0) ** 2
    assert R.drift_penalty(0.9, 1.0, power=1) == abs(0.9 - 1.0)
    assert R.drift_penalty(0.3, 0.4, power=1) == abs((0.3 - 0.4) / 0.4)
    speed = np.array([0.9, 1.0, 1.3, 1.2])
    v0 = np.array([1.0, 1.0, 1.2, 1.0])
    for power in (1, 2):
        d, d_loo = R.drift_credit(speed, float(speed.mean()), v0, power)
        assert abs(d - _pen((1.1 - 1.05) / 1.05, power)) < 1e-15
        # bird 2 removed: s = 3.1/3, v0 = 1
        assert abs(d_loo[2] - _pen(3.1 / 3 - 1.0, power)) < 1e-15
        # bird 0 removed: s = 3.5/3, v0 = 3.2/3
        assert abs(d_loo[0] - _pen((3.5 - 3.2) / 3.2, power)) < 1e-15


def test_flock_v1_cube_side_replaces_its_default_box():
    from flockenv import flock_v1
    from flockenv.env.config import with_task

    assert flock_v1.config(L=3).N == 27  # not the default 64 x 4 x 4
    assert flock_v1.parallel_env(L=4).n_birds == 64
    assert flock_v1.config(L=3, box=(6, 3, 3)).N == 54  # an explicit box still wins
    assert "box" not in with_task("flock_v1", {"L": 3})
    assert with_task("flock_v0", {"L": 3}) == {"L": 3}
