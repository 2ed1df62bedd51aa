"""SimConfig rejects wrong types with ConfigError naming the field, not a bare int() error."""

import math

import numpy as np
import pytest

from flockenv.sim import ConfigError, SimConfig

BAD = [
    ({"L": "abc"}, "L"),
    ({"L": [4, 4]}, "L"),
    ({"L": None}, "L"),
    ({"L": math.nan}, "L"),
    ({"L": math.inf}, "L"),
    ({"L": True}, "L"),
    ({"L": 1}, "L"),
    ({"box": ["a", "b", "c"]}, "box"),
    ({"box": [None, 4, 4]}, "box"),
    ({"box": [4, 4, math.nan]}, "box"),
    ({"box": "abc"}, "box"),
    ({"box": {"a": 1, "b": 2, "c": 3}}, "box"),
    ({"box": 4}, "box"),
    ({"box": [4, 4]}, "box"),
    ({"box": [4, 4, 4], "L": "abc"}, "L"),
    ({"n_c": "abc"}, "n_c"),
    ({"n_c": None}, "n_c"),
    ({"n_c": [6]}, "n_c"),
    ({"n_c": math.nan}, "n_c"),
    ({"T": -1}, "T"),
    ({"T": None}, "T"),
    ({"J": [1.0]}, "J"),
    ({"init_file": 3}, "init_file"),
    ({"init_file": ["a.npz"]}, "init_file"),
]


@pytest.mark.parametrize("kw,field", BAD, ids=str)
def test_from_dict_names_the_field(kw, field):
    with pytest.raises(ConfigError, match=rf"^{field}="):
        SimConfig.from_dict(kw)


@pytest.mark.parametrize(
    "kw,field",
    [*[b for b in BAD if b[0].get("box") is not None or "box" not in b[0]],
     ({"v0_spread": "a"}, "v0_spread"), ({"v0_spread": None}, "v0_spread")],
    ids=str,
)  # fmt: skip
def test_constructor_names_the_field(kw, field):
    with pytest.raises(ConfigError, match=rf"^{field}="):
        SimConfig(**kw)


def test_l_list_hints_at_box():
    with pytest.raises(ConfigError, match="box="):
        SimConfig(L=[8, 4, 4])


def test_accepted_spellings():
    assert SimConfig(L=4.0).N == 64
    assert SimConfig(L=np.int64(4)).N == 64
    assert SimConfig(box=(8, 4, 4), L=None).N == 128
    assert SimConfig.from_dict({"box": [np.int64(6), 4, 4.0]}).N == 96
    assert SimConfig(n_c=6.0, interaction="topological", L=4).n_c == 6
    assert SimConfig(init="snapshot", init_file="x.npz").init_file == "x.npz"
