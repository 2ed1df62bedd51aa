"""Credit diagnostics (agents.diagnostics.credit): kick response, spread, memory, gradients."""

import math

import numpy as np
import pytest

from agents.diagnostics.credit import (
    credit_autocorrelation,
    credit_spread,
    gradient_check,
    kick_response,
    lag_autocorrelation,
)


def test_a_kick_leaves_the_bird_but_stays_in_the_group():
    rows = kick_response((3, 3, 3), seeds=[0, 1, 2], decisions=20)
    assert [r["decision"] for r in rows] == list(range(1, 21))
    assert rows[0]["t"] == pytest.approx(0.1)
    # Alignment conserves sum_j v_j: N x the group-speed change starts at the kick (to
    # first order; the controller and |v| nonlinearity take a few per cent in 0.1 t.u.) ...
    assert rows[0]["group"] == pytest.approx(1.0, abs=0.05)
    assert rows[9]["group"] > 0.8
    # ... while the bird's own offset relaxes at the alignment rate ~ J n_c (n_c ~ 6-8).
    assert rows[0]["own"] > 0.4
    assert abs(rows[9]["own"]) < 0.1 + 3 * rows[9]["own_se"]


@pytest.mark.parametrize(
    "kw", [dict(seeds=[0]), dict(seeds=[0, 1], decisions=0), dict(seeds=[0, 1], kick=0.0)]
)
def test_bad_arguments_raise(kw):
    with pytest.raises(ValueError, match="kick_response"):
        kick_response((3, 3, 3), **kw)


def test_credit_spread_difference_vs_impulse():
    # A flock made 20 % fast (the snapshot's velocities scaled): s and every s_-i =
    # (N s - |v_i|) / (N - 1) lie above v0 (|s - s_-i| = ||v_i| - s| / 26 < 0.02 v0 for
    # speeds within 0.5 v0 of s, and 5 decisions of marginal control move s by < 0.1 %).
    kw = dict(seeds=[0], steps=5, start_speed=1.2)
    d = credit_spread((3, 3, 3), credit="difference", **kw)
    i = credit_spread((3, 3, 3), credit="impulse", **kw)
    assert d["N"] == i["N"] == 27
    # The same correlation part (removal) under both credits, to the bit.
    assert d["corr_sd"] == i["corr_sd"] and d["corr_mean"] == i["corr_mean"]
    # Then the power-1 penalty |s - v0| is linear across all the counterfactuals, and the
    # removal drift parts, N w (|s_-i - v0| - |s - v0|) / v0, sum to w (sum_i s_-i - N s)
    # / v0 = 0 over birds: a mean of zero to rounding. The spread is positive for both.
    assert abs(d["drift_mean"]) < 1e-9
    assert d["drift_sd"] > 0 and i["drift_sd"] > 0


def test_credit_spread_of_a_flock_at_v0_is_not_zero_mean():
    # The identity above needs s away from v0: a flock started at v0 has birds whose
    # removal moves s_-i across v0, and then the drift parts no longer cancel (the
    # case a cached snapshot near v0 gives; what made the test depend on the cache).
    d = credit_spread((3, 3, 3), seeds=[0], credit="difference", steps=5, start_speed=1.0)
    assert abs(d["drift_mean"]) > 1e-3


def test_start_speed_sets_the_group_speed_and_keeps_the_rest():
    from agents.diagnostics.credit import ENV_DEFAULTS, _reset
    from flockenv import flock_v1

    env = flock_v1.parallel_env(**{**ENV_DEFAULTS, "box": (3, 3, 3)})
    _reset(env, 0)
    plain = env.sim.get_state()
    _reset(env, 0, start_speed=1.3)
    fast = env.sim.get_state()
    speed = np.linalg.norm(fast.vel, axis=1)
    assert speed.mean() == pytest.approx(1.3 * env.config.v0, rel=1e-12)
    k = speed.mean() / np.linalg.norm(plain.vel, axis=1).mean()
    np.testing.assert_allclose(fast.vel, k * plain.vel, rtol=1e-12)
    np.testing.assert_array_equal(fast.pos, plain.pos)
    with pytest.raises(ValueError, match="start_speed"):
        _reset(env, 0, start_speed=0.0)


def test_credit_spread_rejects_team_credit():
    with pytest.raises(ValueError, match="credit_spread"):
        credit_spread((3, 3, 3), seeds=[0], credit="team")


def test_discounted_returns_match_the_definition():
    import numpy as np

    from agents.diagnostics.credit import _discounted

    r = np.random.default_rng(0).normal(size=(7, 3))
    for gamma in (1.0, 0.9):
        want = np.array(
            [
                [sum(gamma**k * r[t + k, i] for k in range(7 - t)) for i in range(3)]
                for t in range(7)
            ]
        )
        assert np.allclose(_discounted(r, gamma), want, rtol=1e-13, atol=1e-13)


def _uniform_mode_fd_bias(decisions):
    # -(w/v0) mean_t EMA_t(t_elapsed): the drift term's response to a shared force bias
    # in the gradient check's env, for a flock above v0 throughout.
    from agents.diagnostics.credit import GRADIENT_ENV
    from flockenv import flock_v1

    env = flock_v1.parallel_env(**{**GRADIENT_ENV, "box": (3, 3, 3), "w_corr": 0.0})
    c = env.config
    h, ema, total = c.substeps * c.dt, 0.0, 0.0
    for t in range(decisions):
        ema += env._avg_rate * ((t + 1) * h - ema)
        total += ema
    return -c.w_drift / c.v0 * total / decisions


def test_finite_difference_of_the_drift_term_is_the_uniform_mode_response():
    # Drift term only (w_corr = 0), power 1, flocks started 15 % faster than v0 (the
    # snapshots' velocities scaled), which stay faster for 2 time units under zero force:
    # J(b) = -w mean_t (s_avg,t - v0)/v0, and a shared force b along every v_hat raises
    # every speed by b per unit time (exactly so for a polarised flock: alignment
    # conserves sum_j v_j), so dJ/db = -(w/v0) mean_t EMA_t(t_elapsed).
    rows = gradient_check(
        (3, 3, 3),
        [0, 1],
        credits=("team",),
        decisions=20,
        env_kwargs={"w_corr": 0.0},
        start_speed=1.15,
    )
    (row,) = rows
    # s_avg starts at s: 15 % fast, for both seeds (the standard error is rounding).
    assert row["start_drift"] == pytest.approx(0.15, abs=1e-12)
    assert row["start_drift_se"] < 1e-12
    want = _uniform_mode_fd_bias(20)
    # Misalignment (1 - Phi ~ 1-2 % here) makes the response slightly sub-linear.
    assert row["fd_bias"] == pytest.approx(want, rel=0.03)
    # Stiffer (c < 0: restoring) is better for a flock that is too fast.
    assert row["fd_slope"] < 0


def test_impulse_credit_gradient_points_where_the_team_gradient_points():
    # Impulse credit is factored to first order: its score-function estimate of the
    # shared-bias gradient (gamma = 1) estimates the team finite difference itself.
    # Flocks started 15 % fast (zero force keeps them fast for the 6 time units).
    rows = gradient_check(
        (3, 3, 3),
        [0, 1, 2, 3],
        credits=("impulse",),
        decisions=60,
        env_kwargs={"w_corr": 0.0},
        start_speed=1.15,
    )
    (row,) = rows
    # Slowing down is better for a fast flock: dJ/db < 0, the uniform-mode response of
    # the test above (-3.0 for 60 decisions).
    assert row["fd_bias"] == pytest.approx(_uniform_mode_fd_bias(60), rel=0.03)
    err = math.hypot(row["g_bias_1_se"], row["fd_bias_se"])
    assert abs(row["g_bias_1"] - row["fd_bias"]) < 4 * err
    assert row["g_bias_1"] < 0 and abs(row["g_bias_1"]) > 2 * row["g_bias_1_se"]


@pytest.mark.parametrize(
    "kw",
    [
        dict(seeds=[0]),
        dict(seeds=[0, 1], credits=()),
        dict(seeds=[0, 1], decisions=1),
        dict(seeds=[0, 1], sigma=0.0),
        dict(seeds=[0, 1], fd_bias=-1.0),
    ],
)
def test_gradient_check_rejects_bad_arguments(kw):
    with pytest.raises(ValueError, match="gradient_check"):
        gradient_check((3, 3, 3), **kw)


def test_lag_autocorrelation_of_ar1_series_is_rho_to_the_lag():
    # 50 AR(1) series x_t = rho x_{t-1} + noise: acf(k) = rho^k. The pooled estimate over
    # 50 x 2000 samples has a standard error ~ sqrt((1 - rho^2) / 1e5) ~ 0.002 and a
    # mean-removal bias ~ -(1 + 4 rho) / T ~ -0.002; 0.012 is five of each.
    rng = np.random.default_rng(0)
    rho, T, N = 0.8, 2000, 50
    x = np.empty((T, N))
    x[0] = rng.normal(size=N) / math.sqrt(1 - rho * rho)
    for t in range(1, T):
        x[t] = rho * x[t - 1] + rng.normal(size=N)
    x += rng.normal(size=N) * 10  # per-series offsets: removed by the per-series mean
    assert lag_autocorrelation(x, 0) == pytest.approx(1.0, abs=1e-12)
    for k in (1, 2, 5):
        assert lag_autocorrelation(x, k) == pytest.approx(rho**k, abs=0.012)
    white = rng.normal(size=(T, N))
    assert abs(lag_autocorrelation(white, 1)) < 5 / math.sqrt(T * N)


@pytest.mark.parametrize("lag", [-1, 9])
def test_lag_autocorrelation_rejects_bad_lags(lag):
    with pytest.raises(ValueError, match="lag_autocorrelation"):
        lag_autocorrelation(np.zeros((10, 3)), lag)


def test_credit_autocorrelation_rows():
    rows = credit_autocorrelation((3, 3, 3), seeds=[0], refreshes=6, lags=(1, 2))
    assert [(r["part"], r["lag"]) for r in rows] == [
        ("corr", 1), ("corr", 2), ("drift", 1), ("drift", 2),
    ]  # fmt: skip
    # One refresh per 10 decisions of 0.1 time units.
    assert [r["lag_t"] for r in rows] == pytest.approx([1.0, 2.0, 1.0, 2.0])
    for r in rows:
        assert r["N"] == 27 and r["seeds"] == 1 and r["acf_se"] == 0.0
        assert -1.0 <= r["acf"] <= 1.0 and r["sd"] > 0


@pytest.mark.parametrize(
    "kw", [dict(credit="team"), dict(seeds=[]), dict(lags=(5,)), dict(lags=(0, 1))]
)
def test_credit_autocorrelation_rejects_bad_arguments(kw):
    args = {"seeds": [0], "refreshes": 6, **kw}
    with pytest.raises(ValueError, match="credit_autocorrelation"):
        credit_autocorrelation((3, 3, 3), **args)


def test_gradient_cli_skips_a_size_with_no_episodes_and_takes_the_episode_length(tmp_path):
    from agents.diagnostics.credit import main

    args = ["--only", "gradient", "--gradient-seeds", "2", "0", "--gradient-decisions", "4"]
    args += ["--gradient-credits", "team", "--gradient-w-corr", "1", "--out", str(tmp_path)]
    assert main(args) == 0
    lines = (tmp_path / "gradient_check.csv").read_text().splitlines()
    assert "4-decision episodes" in lines[0]
    rows = lines[2:]  # the header comment, the column names, then one row per size
    assert len(rows) == 1 and rows[0].startswith("3x3x3,1,team,27,2,")
