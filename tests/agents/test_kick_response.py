"""Kick response (agents.kick_response): the credit horizon of a bird's speed change."""

import pytest

from agents.kick_response import kick_response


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
