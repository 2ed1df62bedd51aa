"""FlockEnvConfig's physics fields are SimConfig's: one default each, one override table."""

import ast
import dataclasses
import math
import re

import pytest

import flockenv.env.flock as flock_module
from flockenv.config import ConfigError
from flockenv.env import FlockEnvConfig, parallel_env
from flockenv.env.config import (
    ENV_PHYSICS_DEFAULTS,
    LATE_DEFAULTS,
    PHYSICS_FIELDS,
    SIM_ONLY_FIELDS,
)
from flockenv.sim import SimConfig

SIM_FIELDS = {f.name: f for f in dataclasses.fields(SimConfig)}
ENV_FIELDS = {f.name: f for f in dataclasses.fields(FlockEnvConfig)}

#: FlockEnvConfig() as it was before the physics fields were derived from SimConfig.
DEFAULTS_BEFORE = {
    "L": 8, "box": None, "J": 1.0, "interaction": "metric", "r_c": 1.2, "n_c": 6, "v0": 1.0,
    "v0_spread": 0.0, "T": 0.01, "dt": 0.01, "init": "lattice", "init_file": None,
    "neighbours": "auto", "skin": 0.4, "max_speed_factor": 20.0, "substeps": 1,
    "max_cycles": 1000, "a_max": 5.0, "features": ["nbr_speed", "alignment", "nbr_count"],
    "speed_obs_max": 4.0, "obs_dtype": "float32", "w_corr": 1.0, "w_drift": 3.0, "w_ind": 0.0,
    "corr_every": 50, "corr_dr": 0.25, "corr_min_pairs": 0.1, "corr_method": "auto",
    "unstable_penalty": 1.0, "warm_start": "none", "warm_start_time": 100.0,
    "warm_start_g": 1.0, "warm_start_lam": 1.0, "warm_start_seed": 0, "n_snapshots": 1,
    "snapshot_dir": None, "render_mode": None, "render_size": 320,
}  # fmt: skip


def test_defaults_unchanged():
    d = FlockEnvConfig().to_dict()
    assert list(d) == list(DEFAULTS_BEFORE)
    for k, v in DEFAULTS_BEFORE.items():
        assert d[k] == v and type(d[k]) is type(v), k


def test_physics_fields_are_simconfigs_in_order_with_its_types():
    expected = [n for n in SIM_FIELDS if n not in SIM_ONLY_FIELDS]
    assert list(PHYSICS_FIELDS) == expected
    assert list(ENV_FIELDS)[: len(expected)] == expected
    for name in PHYSICS_FIELDS:
        assert ENV_FIELDS[name].type == SIM_FIELDS[name].type, name


def test_every_physics_default_is_simconfigs_unless_overridden():
    assert set(ENV_PHYSICS_DEFAULTS) <= set(PHYSICS_FIELDS)
    for name in PHYSICS_FIELDS:
        env_default, sim_default = ENV_FIELDS[name].default, SIM_FIELDS[name].default
        if name in ENV_PHYSICS_DEFAULTS:
            assert env_default == ENV_PHYSICS_DEFAULTS[name]
            assert env_default != sim_default, f"{name}: override equals SimConfig's default"
            assert type(env_default) is type(sim_default), name
        else:
            assert env_default == sim_default, name


def test_forwarded_physics_is_simconfig_defaults_plus_overrides():
    overrides = {k: v for k, v in ENV_PHYSICS_DEFAULTS.items() if k != "neighbours"}
    expected = SimConfig(control="external", **overrides)
    assert FlockEnvConfig().sim_config() == expected
    # With a box, L reads its longest side (the given L = 4 is ignored, as SimConfig does).
    cfg = FlockEnvConfig(L=4, box=[6, 4, 4], v0_spread=0.1, neighbours="cells")
    assert cfg.sim_config() == SimConfig.from_dict(
        {"L": 6, "box": [6, 4, 4], "v0_spread": 0.1, "neighbours": "cells", "T": 0.01,
         "control": "external"}
    )  # fmt: skip
    assert cfg.box == (6, 4, 4) and cfg == FlockEnvConfig.from_dict(cfg.to_dict())


@pytest.mark.parametrize("key", sorted(SIM_ONLY_FIELDS))
def test_sim_only_fields_are_unknown_keys(key):
    with pytest.raises(ConfigError, match=f"unknown config key.*{key}"):
        parallel_env(**{key: 1.0})


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        FlockEnvConfig().L = 4


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"L": "abc"}, "L"),
        ({"L": [4, 4]}, "L"),
        ({"L": None}, "L"),
        ({"L": math.nan}, "L"),
        ({"L": 4.5}, "L"),
        ({"box": ["a", "b", "c"]}, "box"),
        ({"box": [None, 4, 4]}, "box"),
        ({"box": "abc"}, "box"),
        ({"box": {"a": 1, "b": 2, "c": 3}}, "box"),
        ({"box": 4}, "box"),
        ({"box": [4, 4]}, "box"),
        ({"box": [4, 4, 4], "L": "abc"}, "L"),
        ({"n_c": "abc"}, "n_c"),
        ({"n_c": None}, "n_c"),
        ({"T": -1}, "T"),
        ({"T": "abc"}, "T"),
        ({"T": None}, "T"),
        ({"r_c": [1.2]}, "r_c"),
        ({"v0_spread": "a"}, "v0_spread"),
        ({"init_file": 3}, "init_file"),
        ({"interaction": 3}, "interaction"),
        ({"neighbours": "kd-tree"}, "neighbours"),
    ],
    ids=str,
)
def test_wrong_physics_type_raises_config_error_naming_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=rf"^{field}="):
        parallel_env(**kwargs)
    with pytest.raises(ConfigError, match=rf"^{field}="):
        FlockEnvConfig(**kwargs)


def test_accepted_spellings_still_work():
    assert FlockEnvConfig(L=4.0).N == 64
    assert FlockEnvConfig.from_dict({"box": [8, 4, 4], "L": None}).N == 128
    assert FlockEnvConfig.from_yaml(None, ["T=1e-2", "box=[6,4,4]"]).box == (6, 4, 4)


def _table_defaults():
    """``{argument: default}`` from the Arguments table of the flock_v0 docstring."""
    doc = flock_module.__doc__
    table = doc[doc.index("argument               default") :]
    out = {}
    for line in table.splitlines()[2:]:
        if line.startswith("====="):
            break
        m = re.match(r"(\S.*?)\s{2,}(\S.*?)\s{2,}", line)
        names = re.findall(r"``([^`]+)``", m.group(1))
        if len(names) == 1 and "/" in names[0]:  # ``warm_start_g/lam``
            stem, tail = names[0].split("/")
            names = [stem, stem.rsplit("_", 1)[0] + "_" + tail]
        values = re.split(r" / |, ", m.group(2))
        if values == ["see above"]:
            continue
        assert len(values) == len(names), line
        out.update(zip(names, (ast.literal_eval(v) for v in values), strict=True))
    return out


def test_docstring_table_defaults_match_the_config():
    table = _table_defaults()
    assert {"L", "T", "J", "neighbours", "render_size"} <= set(table)
    cfg = FlockEnvConfig()
    # to_dict() leaves out the fields added after the first release at their defaults.
    defaults = {**cfg.to_dict(), **{k: getattr(cfg, k) for k in LATE_DEFAULTS}}
    for name, value in table.items():
        assert defaults[name] == value, name


def test_class_docstring_lists_the_physics_fields():
    doc = " ".join(FlockEnvConfig.__doc__.split())
    listed = re.search(r"``(L, box, .*?)``", doc).group(1).split(", ")
    assert listed == list(PHYSICS_FIELDS)
