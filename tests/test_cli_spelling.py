"""One spelling per concept: --out, --restart, --threads; the old spellings warn and still work."""

import argparse
import warnings
from pathlib import Path

import pytest

from flockenv import config as fc

ROOT = Path(__file__).resolve().parents[1]


def _simulate():
    from flockenv.cli import build_parser

    return build_parser()


def _sweep():
    from flockenv.sweep.cli import build_parser

    return build_parser()


def _reproduce():
    from flockenv.paper.reproduce import build_parser

    return build_parser()


def _train():
    from agents.train import build_parser

    return build_parser()


def _search_law():
    from agents.search import build_parser

    return build_parser()


def _analyze():
    from agents.analyze import build_parser

    return build_parser()


def _frontier():
    from agents.frontier import build_parser

    return build_parser()


def _experiment():
    from agents.experiment import build_parser

    return build_parser()


def _credit():
    from agents.diagnostics.credit import build_parser

    return build_parser()


# command -> (parser factory, positional argv, how main parses, prog, [(old, new, value)])
COMMANDS = {
    "simulate": (
        _simulate,
        ["simulate"],
        "parse_args",
        "flockenv simulate",
        [("--output", "--out", "x.npz"), ("--no-resume", "--restart", None)],
    ),
    "sweep": (
        _sweep,
        ["c.yaml"],
        "parse_args",
        "flockenv sweep",
        [("--threads-per-worker", "--threads", "3")],
    ),
    "reproduce": (
        _reproduce,
        ["fig3"],
        "parse_args",
        "flockenv reproduce",
        [("--output", "--out", "d"), ("--threads-per-worker", "--threads", "3")],
    ),
    "train": (
        _train,
        [],
        "parse_args",
        "flockenv train",
        [("--output", "--out", "d"), ("--no-resume", "--restart", None)],
    ),
    "search-law": (
        _search_law,
        [],
        "parse_intermixed_args",
        "flockenv search-law",
        [("--output", "--out", "d"), ("--no-resume", "--restart", None)],
    ),
    "analyze": (
        _analyze,
        ["baseline:zero"],
        "parse_intermixed_args",
        "flockenv analyze",
        [("--output", "--out", "d")],
    ),
    "frontier": (
        _frontier,
        ["c.yaml"],
        "parse_intermixed_args",
        "flockenv frontier",
        [("--output", "--out", "d")],
    ),
    "experiment": (
        _experiment,
        [],
        "parse_args",
        "flockenv experiment",
        [("--output", "--out", "d")],
    ),
    "credit-diagnostics": (
        _credit,
        [],
        "parse_args",
        "python -m agents.diagnostics.credit",
        [("--output", "--out", "d")],
    ),
}
CASES = [(cmd, old, new, value) for cmd, spec in COMMANDS.items() for old, new, value in spec[4]]


@pytest.fixture(autouse=True)
def fresh_notes(monkeypatch):
    """Each test sees the "said once per process" notes anew."""
    monkeypatch.setattr(fc, "_WARNED", set())


def _parse(cmd, flags):
    factory, positional, method, _, _ = COMMANDS[cmd]
    return getattr(factory(), method)([*positional, *flags])


def _flags(flag, value):
    return [flag] if value is None else [flag, value]


@pytest.mark.parametrize("cmd, old, new, value", CASES)
def test_new_spelling_is_accepted_silently(capsys, cmd, old, new, value):
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        args = _parse(cmd, _flags(new, value))
    dest = new.lstrip("-").replace("-", "_")
    expected = True if value is None else (int(value) if new == "--threads" else value)
    assert getattr(args, dest) == expected
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize("cmd, old, new, value", CASES)
def test_old_spelling_warns_once_and_means_the_same(capsys, cmd, old, new, value):
    prog = COMMANDS[cmd][3]
    message = f"{prog}: {old} is deprecated, use {new}"
    with pytest.warns(DeprecationWarning, match=message):
        old_args = _parse(cmd, _flags(old, value))
    assert old_args == _parse(cmd, _flags(new, value))  # the same Namespace: same behaviour
    with pytest.warns(DeprecationWarning):
        _parse(cmd, _flags(old, value))  # a second use: no second line on stderr
    err = capsys.readouterr().err
    assert err.splitlines().count(message) == 1, err


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
def test_old_spellings_are_only_aliases(cmd):
    # Every parser: an old spelling, where present, is the deprecated alias (never its own
    # option with a meaning of its own), hidden from the usage line.
    parser = COMMANDS[cmd][0]()
    sub = parser
    if cmd == "simulate":
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[
            "simulate"
        ]
    options = {s: a for a in sub._actions for s in a.option_strings}
    for old, new in fc.DEPRECATED_SPELLINGS.items():
        if old in options:
            assert isinstance(options[old], fc._DeprecatedAlias), (cmd, old)
            assert new in options and options[old].dest == options[new].dest
            assert old not in sub.format_usage()
    # The commands that know a concept spell it the new way.
    for _, new, _ in COMMANDS[cmd][4]:
        assert new in options


def test_alias_of_a_missing_option_is_a_programming_error():
    parser = argparse.ArgumentParser(prog="x")
    with pytest.raises(ValueError, match="no option --out"):
        fc.add_deprecated_alias(parser, "--output", "--out")


def test_old_spelling_end_to_end_sweep_dry_run(capsys, tmp_path):
    from flockenv.cli import main

    cfg = str(ROOT / "configs" / "sweep" / "marginal_equilibration.yaml")
    store = str(tmp_path / "store")
    with pytest.warns(DeprecationWarning):
        rc = main(["sweep", cfg, "--store", store, "--threads-per-worker", "2", "--dry-run"])
    cap = capsys.readouterr()
    assert rc == 0 and "10 points, 0 done" in cap.out
    assert cap.err.strip() == "flockenv sweep: --threads-per-worker is deprecated, use --threads"
    assert main(["sweep", cfg, "--store", store, "--threads", "2", "--dry-run"]) == 0
    assert capsys.readouterr().err == ""


def test_old_restart_spelling_reaches_train(monkeypatch, capsys, tmp_path):
    from agents import train
    from agents.train import run as train_run

    seen = {}

    def fake_train(cfg, progress=True, resume=True, handle_signals=True):
        seen["resume"] = resume
        raise train_run.ConfigError("stop here")

    monkeypatch.setattr(train_run, "train", fake_train)
    smoke = str(ROOT / "configs" / "train" / "smoke.yaml")
    with pytest.warns(DeprecationWarning):
        rc = train.main([smoke, "--no-resume", "--output", str(tmp_path / "t"), "--quiet"])
    assert rc == 2 and seen == {"resume": False}
    err = capsys.readouterr().err
    assert "flockenv train: --no-resume is deprecated, use --restart" in err
    assert "flockenv train: --output is deprecated, use --out" in err
    assert train.main([smoke, "--out", str(tmp_path / "u"), "--quiet"]) == 2
    assert seen == {"resume": True}
