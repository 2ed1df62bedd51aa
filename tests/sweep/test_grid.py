import pytest
import yaml

from flockenv.sim import ConfigError
from flockenv.simulate import _identity
from flockenv.sweep import expand_grid, load_sweep, run_identity, sweep_from_dict


def test_expand_grid_product_order_and_zipped_axis():
    pts = expand_grid(
        {
            "seed": [0, 1],
            "law": [{"control": "linear", "g": 0.1}, {"control": "marginal", "lam": 0.5}],
            "L": 4,  # a scalar is a one-element axis
        }
    )
    assert len(pts) == 4
    assert pts[0] == {"seed": 0, "control": "linear", "g": 0.1, "L": 4}
    assert pts[1] == {"seed": 0, "control": "marginal", "lam": 0.5, "L": 4}
    assert [p["seed"] for p in pts] == [0, 0, 1, 1]  # last axis varies fastest
    assert expand_grid(None) == [{}]


def test_expand_grid_rejects_empty_and_mixed_axes():
    with pytest.raises(ConfigError, match="empty"):
        expand_grid({"seed": []})
    with pytest.raises(ConfigError, match="mixes"):
        expand_grid({"law": [{"control": "linear"}, 3]})


def test_box_lists_are_values_not_axes(tmp_path, make_tiny):
    data = make_tiny(tmp_path)
    data["grid"] = {"box": [[6, 3, 3], [3, 3, 3]], "seed": [0]}
    spec = sweep_from_dict(data)
    assert sorted(p.sim.N for p in spec.points) == [27, 54]


def test_points_are_validated_named_by_identity_and_deduplicated(tmp_path, make_tiny):
    data = make_tiny(tmp_path, seeds=(0, 1))
    # The same run written twice (base already has T=5e-4) collapses into one point.
    data["blocks"] = [
        {
            "set": {"T": 5.0e-4},
            "grid": {"control": ["marginal"], "lam": [0.1], "L": [3], "seed": [0]},
        }
    ]
    spec = sweep_from_dict(data)
    assert len(spec.points) == 4
    for p in spec.points:
        assert run_identity(p.sim, p.run) == _identity(p.sim, p.run)
        assert p.run.output == str(tmp_path / "results" / f"{p.run_id}.npz")
    assert len({p.run_id for p in spec.points}) == 4
    lin = [p for p in spec.points if p.sim.control == "linear"]
    assert all(p.sim.g == 1.0e-2 for p in lin)
    # A block's `set:` really changes its points.
    data["blocks"][0]["set"] = {"steps": 800}
    spec2 = sweep_from_dict(data)
    assert len(spec2.points) == 5
    assert [p.run.steps for p in spec2.points].count(800) == 1


@pytest.mark.parametrize(
    "grid, match",
    [
        ({"gee": [1.0]}, "gee"),
        ({"sim.steps": [10]}, "unknown sim field"),
        ({"output": ["x.npz"]}, "output"),
        ({"T": [-1.0]}, "T"),
    ],
    ids=["unknown", "wrong-section", "output", "invalid-value"],
)
def test_bad_keys_raise_config_error(tmp_path, make_tiny, grid, match):
    data = make_tiny(tmp_path)
    data["grid"] = grid
    with pytest.raises(ConfigError, match=match):
        sweep_from_dict(data)


def test_unknown_top_level_key_and_overrides(tmp_path, make_tiny):
    data = make_tiny(tmp_path)
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump({**data, "gird": {}}))
    with pytest.raises(ConfigError, match="gird"):
        load_sweep(path)
    path.write_text(yaml.safe_dump(data))
    spec = load_sweep(path, overrides=["J=2.0"], store=tmp_path / "other")
    assert all(p.sim.J == 2.0 for p in spec.points)
    assert spec.store == tmp_path / "other"
