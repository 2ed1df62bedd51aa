"""Dotted overrides reach list items (``controllers.0.g=0.2``); bad indices name the length."""

from pathlib import Path

import pytest

from flockenv.config import ConfigError, apply_overrides

ROOT = Path(__file__).resolve().parents[1]


def _data():
    return {
        "controllers": [{"name": "linear", "g": 0.01}, {"name": "marginal", "lam": 0.01}],
        "sizes": [3, [4, 3, 3]],
        "env": {"T": 0.01},
        "seed": 0,
        "empty": None,
    }


def test_index_reaches_a_mapping_in_a_list():
    d = apply_overrides(_data(), ["controllers.0.g=0.2", "controllers.1.lam=3e-3"])
    assert d["controllers"] == [{"name": "linear", "g": 0.2}, {"name": "marginal", "lam": 0.003}]


def test_index_replaces_a_list_item_and_nests():
    d = apply_overrides(_data(), ["sizes.1=[8,4,4]", "sizes.1.0=16"])
    assert d["sizes"] == [3, [16, 4, 4]]


def test_sections_still_work_and_empty_sections_are_filled():
    d = apply_overrides(_data(), {"env.T": 0.02, "env.new.k": 1, "empty.x": 2})
    assert d["env"] == {"T": 0.02, "new": {"k": 1}} and d["empty"] == {"x": 2}


@pytest.mark.parametrize(
    "override, match",
    [
        ("controllers.2.g=1", r"index 2 out of range for 'controllers', a list of 2 item\(s\)"),
        ("controllers.-1.g=1", r"index -1 out of range .*valid indices: 0 to 1"),
        ("sizes.1.3=1", r"index 3 out of range for 'sizes.1', a list of 3 item\(s\)"),
        (
            "controllers.g=1",
            r"'controllers' is a list of 2 item.*not a section.*controllers.0",
        ),
        ("seed.x=1", r"'seed' is int 0, not a section"),
        ("controllers.0.g.x=1", r"'controllers.0.g' is float"),
    ],
)
def test_bad_index_or_path_names_it(override, match):
    with pytest.raises(ConfigError, match=match):
        apply_overrides(_data(), [override])


def test_empty_list_says_so():
    with pytest.raises(ConfigError, match="a list of 0 item.*the list is empty"):
        apply_overrides({"seeds": []}, ["seeds.0=1"])


def test_eval_config_one_controller_overridden():
    from baselines.evaluate.config import load_config

    path = ROOT / "configs" / "eval" / "flock_v1.yaml"
    base = load_config(path)
    cfg = load_config(path, ["controllers.0.g=0.2", "sizes.1.seeds=[7]"])
    assert cfg.controllers[0] == {**base.controllers[0], "g": 0.2}
    assert cfg.controllers[1:] == base.controllers[1:]
    assert cfg.sizes[1].seeds == (7,) and cfg.sizes[0] == base.sizes[0]
    n = len(base.controllers)
    with pytest.raises(ConfigError, match=rf"index {n} out of range .* a list of {n} item"):
        load_config(path, [f"controllers.{n}.g=0.2"])
