from pathlib import Path

import pytest
import yaml

from flockenv.sim import ConfigError, SimConfig

ROOT = Path(__file__).resolve().parents[3]


def test_defaults_and_derived():
    c = SimConfig()
    assert c.N == 16**3 and c.box_array.tolist() == [16.0, 16.0, 16.0]
    assert c.noise_std == pytest.approx((2 * c.T * c.dt) ** 0.5)
    e = SimConfig(box=(12, 4, 3))
    assert e.N == 144


@pytest.mark.parametrize(
    "kw,field",
    [
        ({"Tx": 1}, "Tx"),
        ({"T": -0.1}, "T"),
        ({"r_c": 8.0}, "r_c"),
        ({"L": 4, "r_c": 2.0}, "r_c"),
        ({"dt": 0.2}, "dt"),
        ({"dt": 0.0}, "dt"),
        ({"control": "cubic"}, "control"),
        ({"interaction": "voronoi"}, "interaction"),
        ({"L": 2.5}, "L"),
        ({"box": (8, 8)}, "box"),
        ({"v0": 0.0}, "v0"),
        ({"g": -1.0}, "g"),
        ({"n_c": 0}, "n_c"),
        ({"init": "snapshot"}, "init_file"),
        ({"J": float("nan")}, "J"),
        ({"T": "hot"}, "T"),
    ],
    ids=lambda v: str(v),
)
def test_bad_values_name_the_field(kw, field):
    with pytest.raises(ConfigError, match=field):
        SimConfig.from_dict(kw)


def test_yaml_round_trip_and_overrides(tmp_path):
    c = SimConfig(L=8, control="linear", g=1.0e-3, T=0.02, box=(16, 4, 4))
    p = tmp_path / "c.yaml"
    p.write_text(yaml.safe_dump(c.to_dict()))
    assert SimConfig.from_yaml(p) == c
    d = SimConfig.from_yaml(p, ["g=1e-2", "box=[8,8,8]", "interaction=topological"])
    assert d.g == 0.01 and d.N == 512 and d.interaction == "topological"
    with pytest.raises(ConfigError, match="key=value"):
        SimConfig.from_yaml(p, ["g"])


def test_every_sim_config_file_loads():
    files = sorted((ROOT / "configs" / "sim").glob("*.yaml"))
    assert files, "configs/sim/ should hold at least the default config"
    for f in files:
        SimConfig.from_yaml(f)
