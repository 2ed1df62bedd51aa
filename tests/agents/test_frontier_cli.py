"""``flockenv frontier`` without CONFIG names CONFIG (not the optional overrides)."""

import pytest

from flockenv import cli


@pytest.mark.parametrize("argv", [[], ["--quiet"], ["seeds=[0]"], ["--quiet", "seeds=[0]"]])
def test_missing_config_is_named(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        cli.main(["frontier", *argv])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    last = err.strip().splitlines()[-1]
    assert last.startswith("flockenv frontier: error: the following argument is required: CONFIG")
    assert "configs/frontier/quick.yaml" in last and "overrides" not in last
    assert err.startswith("usage: flockenv frontier CONFIG [key=value ...]")


def test_config_then_overrides_still_parse():
    from agents.frontier import build_parser

    args = build_parser().parse_intermixed_args(["c.yaml", "seeds=[0]", "--quiet", "x=1"])
    assert args.config == "c.yaml" and args.overrides == ["seeds=[0]", "x=1"] and args.quiet
