"""Credit diagnostics (agents.credit_diagnostics): kick response and credit spread."""

import pytest

from agents.credit_diagnostics import credit_spread, kick_response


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
    d = credit_spread((3, 3, 3), seeds=[0], credit="difference", steps=5)
    i = credit_spread((3, 3, 3), seeds=[0], credit="impulse", steps=5)
    assert d["N"] == i["N"] == 27
    # The same correlation part (removal) under both credits, to the bit.
    assert d["corr_sd"] == i["corr_sd"] and d["corr_mean"] == i["corr_mean"]
    # Removal drift parts sum to ~0 over birds (power 1, s_-i on the side of s): a mean
    # of zero to rounding; the spread is positive for both.
    assert abs(d["drift_mean"]) < 1e-9
    assert d["drift_sd"] > 0 and i["drift_sd"] > 0


def test_credit_spread_rejects_team_credit():
    with pytest.raises(ValueError, match="credit_spread"):
        credit_spread((3, 3, 3), seeds=[0], credit="team")
