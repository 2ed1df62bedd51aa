"""Bug 1: one parsing of values, YAML 1.2 floats in files and overrides, at every depth."""

import importlib.util
from pathlib import Path

import pytest
import yaml

from flockenv.cli import main
from flockenv.config import (
    ConfigError,
    apply_overrides,
    load_yaml_mapping,
    parse_overrides,
    yaml_load,
)
from flockenv.simulate import load_run_configs

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    "text,value",
    [
        ("1e-3", 1e-3),
        ("3e-4", 3e-4),
        ("1e5", 1e5),
        ("1E5", 1e5),
        ("+2e3", 2e3),
        ("-2E-3", -2e-3),
        (".5", 0.5),
        ("-.5", -0.5),
        ("1.5e3", 1.5e3),  # YAML 1.1 needs a signed exponent: a string for PyYAML
        ("5.0e-4", 5e-4),
        ("0.25", 0.25),
        ("1_000.5", 1000.5),
    ],
)
def test_yaml12_floats_are_floats(text, value):
    out = yaml_load(text)
    assert isinstance(out, float) and out == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize(
    "text,value",
    [
        ("3", 3),
        ("-7", -7),
        ("1_000", 1000),
        ("true", True),
        ("abc", "abc"),
        ("1e", "1e"),
        ("e5", "e5"),
        ("1.2.3", "1.2.3"),
        ("'1e-3'", "1e-3"),  # quoted: a string, however numeric it looks
        ('"3e-4"', "3e-4"),
        ('"12"', "12"),
        ("v1e3", "v1e3"),
    ],
)
def test_ints_bools_and_quoted_strings_keep_their_type(text, value):
    out = yaml_load(text)
    assert out == value and type(out) is type(value)


def test_pyyaml_itself_is_not_changed():
    # The extra resolver lives on a SafeLoader subclass; yaml.safe_load is YAML 1.1 still.
    assert yaml.safe_load("1e-3") == "1e-3"
    assert yaml_load("1e-3") == 1e-3


def test_file_values_are_floats_in_nested_sections_and_lists(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text(
        "lr: 3e-4\n"
        "steps: 1000\n"
        "ppo:\n"
        "  learning_rate: 3e-4\n"
        "  ent_coef: 1e-3\n"
        "  policy_kwargs: {net_arch: [8], log_std_init: -3e0}\n"
        "gs: [1e-3, 1e-2, .5, 1]\n"
        "name: '1e-3'\n"
        'tag: "2e5"\n'
        "runs:\n"
        "  - {g: 1E5}\n"
    )
    d = load_yaml_mapping(p)
    assert d["lr"] == 3e-4 and isinstance(d["lr"], float)
    assert d["steps"] == 1000 and isinstance(d["steps"], int)
    assert d["ppo"]["learning_rate"] == 3e-4 and isinstance(d["ppo"]["learning_rate"], float)
    assert d["ppo"]["ent_coef"] == 1e-3 and isinstance(d["ppo"]["ent_coef"], float)
    assert d["ppo"]["policy_kwargs"] == {"net_arch": [8], "log_std_init": -3.0}
    assert d["gs"] == [1e-3, 1e-2, 0.5, 1] and [type(g) for g in d["gs"]] == [float] * 3 + [int]
    assert d["name"] == "1e-3" and d["tag"] == "2e5"
    assert d["runs"][0]["g"] == 1e5 and isinstance(d["runs"][0]["g"], float)


def test_overrides_are_parsed_the_same_way():
    d = parse_overrides(
        ["ppo.learning_rate=3e-4", "ent_coef=1e-3", "n=10", "box=[1e1, 8, 8]", "s='1e-3'"]
    )
    assert d["ppo.learning_rate"] == 3e-4 and isinstance(d["ppo.learning_rate"], float)
    assert d["ent_coef"] == 1e-3 and isinstance(d["ent_coef"], float)
    assert d["n"] == 10 and isinstance(d["n"], int)
    assert d["box"] == [10.0, 8, 8]
    assert d["s"] == "1e-3"
    data = apply_overrides({"ppo": {"n_steps": 32}}, ["ppo.learning_rate=3e-4", "ppo.x.y=1E5"])
    assert data == {"ppo": {"n_steps": 32, "learning_rate": 3e-4, "x": {"y": 1e5}}}
    assert isinstance(data["ppo"]["x"]["y"], float)


def test_simulate_configs_accept_exponent_floats(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_text("sim: {L: 4, T: 1e-3, v0: 1E-1}\nrun: {steps: 100, thermalize: 0}\n")
    sim, _ = load_run_configs(p, ["sim.dt=1e-2"])
    assert (sim.T, sim.v0, sim.dt) == (1e-3, 0.1, 0.01)


def test_malformed_yaml_is_a_one_line_config_error(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("a: 1\nb: [1, 2\nc: 3\n")
    with pytest.raises(ConfigError) as err:
        load_yaml_mapping(p)
    msg = str(err.value)
    assert str(p) in msg and "line" in msg and "\n" not in msg
    with pytest.raises(ConfigError, match="override 'L=\\[4,4'") as err:
        parse_overrides(["L=[4,4"])
    assert "\n" not in str(err.value)


@pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is None, reason="needs the train extra"
)
def test_train_gets_float_learning_rate_and_ent_coef_from_overrides(tmp_path, capsys):
    # Reported: 3e-4 reached SB3 as the string "3e-4" (AssertionError), 1e-3 as ent_coef a
    # TypeError after the first rollout.
    rc = main(
        [
            "train",
            str(ROOT / "configs" / "train" / "smoke.yaml"),
            "ppo.learning_rate=3e-4",
            "ppo.ent_coef=1e-3",
            "--out",
            str(tmp_path / "t"),
            "--quiet",
        ]
    )
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert (tmp_path / "t" / "model.zip").exists()


# ------------------------------------------------------------ one loader for the workflows
def test_load_dataclass_config_reads_a_file_plus_overrides(tmp_path):
    from dataclasses import dataclass, field

    from flockenv.config import load_dataclass_config

    @dataclass(frozen=True)
    class Plain:  # no from_dict: dataclass_from_dict builds it
        lr: float = 1.0
        env: dict = field(default_factory=dict)
        names: tuple = ()

    path = tmp_path / "c.yaml"
    path.write_text("lr: 1e-3\nenv: {T: 0.01}\n")
    assert load_dataclass_config(Plain) == Plain()  # no file: the defaults
    cfg = load_dataclass_config(Plain, path, ["env.T=0.02"])
    assert cfg == Plain(lr=1e-3, env={"T": 0.02})
    seen = []
    cfg = load_dataclass_config(
        Plain,
        path,
        {"lr": 2},
        prepare=lambda d: d.update(names=("a",)),
        validate=seen.append,
    )
    assert cfg == Plain(lr=2.0, env={"T": 0.01}, names=("a",)) and seen == [cfg]
    with pytest.raises(ConfigError, match=r"unknown config key\(s\) \['bogus'\]"):
        load_dataclass_config(Plain, path, ["bogus=1"])
    with pytest.raises(FileNotFoundError):
        load_dataclass_config(Plain, tmp_path / "missing.yaml")


@pytest.mark.parametrize(
    "module",
    [
        "agents.train.config",
        "agents.search.config",
        "agents.analyze.config",
        "agents.frontier.config",
        "baselines.evaluate.config",
        "agents.es.config",
    ],
)
def test_every_workflow_config_loads_through_the_one_loader(module):
    import importlib
    import inspect

    source = inspect.getsource(importlib.import_module(module).load_config)
    assert "load_dataclass_config(" in source and "load_yaml_mapping" not in source
