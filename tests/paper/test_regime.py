"""The regime map: each window edge solves its defining equation; bad input raises."""

from __future__ import annotations

import math

import pytest

from flockenv.paper import regime
from flockenv.theory import (
    linear_lattice_correlation_length,
    linear_mean_speed_moments,
    marginal_mean_speed_moments,
    marginal_speed_shift,
    marginal_xi_ratio,
    massless_correlation_length,
)

BOX = (16, 4, 4)


def test_linear_window_edges_solve_eq10_made_quantitative():
    w = regime.linear_window(0.01, BOX, 27)
    drift = float(linear_mean_speed_moments(27, w.lo, 0.01, 1.0)[0]) - 1
    ratio = linear_lattice_correlation_length(w.hi, BOX) / massless_correlation_length(BOX)
    assert drift == pytest.approx(regime.DRIFT_MAX, rel=1e-5)
    assert ratio == pytest.approx(regime.RATIO_MIN, rel=1e-5)
    assert w.open == (w.lo <= w.hi)
    assert w.margin == pytest.approx(math.log10(w.hi / w.lo))


def test_marginal_drift_is_the_uniform_mode_plus_the_local_shift():
    lam, tau = 0.01, 0.05
    uniform = float(marginal_mean_speed_moments(27, lam, tau, 1.0)[0]) - 1
    assert regime.marginal_drift(lam, tau, 27) == pytest.approx(
        uniform + marginal_speed_shift(lam, tau, (3, 3, 3)), rel=1e-12
    )


def test_marginal_window_lower_edge_is_the_first_speed_flat_grid_point():
    tau = 0.05
    w = regime.marginal_window(tau, BOX, 27)
    k = regime.LAM_GRID.index(w.lo)
    assert abs(regime.marginal_drift(w.lo, tau)) <= regime.DRIFT_MAX
    assert all(abs(regime.marginal_drift(x, tau)) > regime.DRIFT_MAX for x in regime.LAM_GRID[:k])
    assert float(marginal_xi_ratio(w.hi, tau, BOX)) == pytest.approx(regime.RATIO_MIN, rel=1e-5)


def test_a_map_cell_and_its_files(tmp_path):
    rows = regime.regime_map([0.002, 0.05], [8, 16])
    assert len(rows) == 4
    for r in rows:
        assert r["box"] == f"{r['L_max']}x4x4" and r["N_max"] == 16 * r["L_max"]
        assert 0 <= r["linear_best_ratio"] <= 1.0 + 1e-9
        assert r["linear_open"] == (r["linear_best_ratio"] >= regime.RATIO_MIN - 1e-6)
    csv = regime.write_map(rows, tmp_path / "m.csv", "# header")
    assert csv.read_text().splitlines()[0] == "# header"
    assert regime.plot_map(rows, tmp_path / "m.png").stat().st_size > 0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"tau": -1.0}, "tau"),
        ({"n_min": 1}, "n_min"),
        ({"box": (16, 4)}, "box"),
        ({"ratio_min": 1.5}, "ratio_min"),
        ({"drift_max": 0.0}, "drift_max"),
    ],
)
def test_bad_input_names_the_argument(kwargs, field):
    args = {"tau": 0.01, "box": BOX, "n_min": 27, **kwargs}
    with pytest.raises(ValueError, match=field):
        regime.linear_window(args.pop("tau"), args.pop("box"), args.pop("n_min"), **args)


def test_marginal_drift_needs_a_cube():
    with pytest.raises(ValueError, match="n_min"):
        regime.marginal_drift(0.1, 0.05, 28)
