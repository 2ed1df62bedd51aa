"""Bug 5: `simulate` says when it skipped, and names its default output after the config."""

import re
from pathlib import Path

import pytest

from flockenv.cli import main
from flockenv.simulate import DEFAULT_OUTPUT, default_output, load_run_configs

ROOT = Path(__file__).resolve().parents[2]
TINY = ["L=4", "T=0.01", "run.steps=100", "run.thermalize=0", "--quiet"]


def test_default_output_is_default_npz_only_for_the_embedded_default():
    assert DEFAULT_OUTPUT == "runs/default.npz"
    assert load_run_configs(None)[1].output == "runs/default.npz"
    assert load_run_configs(ROOT / "configs" / "sim" / "default.yaml")[1].output == DEFAULT_OUTPUT
    # Overrides that give the default values back are the default run.
    assert load_run_configs(None, ["L=16", "run.seed=0"])[1].output == DEFAULT_OUTPUT
    other = load_run_configs(None, ["L=5"])[1].output
    assert re.fullmatch(r"runs/[0-9a-f]{12}\.npz", other)
    assert load_run_configs(None, ["L=5"])[1].output == other  # stable
    assert load_run_configs(None, ["L=6"])[1].output != other
    assert load_run_configs(None, ["run.seed=1"])[1].output not in (other, DEFAULT_OUTPUT)
    assert load_run_configs(None, ["L=5", "run.output=x/y.npz"])[1].output == "x/y.npz"
    sim, run = load_run_configs(None, ["L=5"])
    assert default_output(sim, run) == other


def test_default_output_of_a_file_without_output(tmp_path):
    p = tmp_path / "r.yaml"
    p.write_text("sim: {L: 5}\nrun: {steps: 100}\n")
    out = load_run_configs(p)[1].output
    assert re.fullmatch(r"runs/[0-9a-f]{12}\.npz", out)
    q = tmp_path / "other_name.yaml"
    q.write_text("# the same run\nrun: {steps: 100}\nsim: {L: 5, T: 0.05}\n")
    assert load_run_configs(q)[1].output == out  # named after the config, not the file


def test_second_run_says_it_skipped(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *TINY]) == 0
    first = capsys.readouterr().out
    path = re.match(r"wrote (\S+)", first).group(1)
    assert re.fullmatch(r"runs/[0-9a-f]{12}\.npz", path) and (tmp_path / path).exists()
    mtime = (tmp_path / path).stat().st_mtime_ns
    assert main(["simulate", *TINY]) == 0
    second = capsys.readouterr().out
    assert "wrote" not in second
    assert f"{path} already holds this run: skipped" in second
    assert (tmp_path / path).stat().st_mtime_ns == mtime
    assert main(["simulate", *TINY, "--overwrite"]) == 0
    assert capsys.readouterr().out.startswith(f"wrote {path}")


def test_a_different_config_is_not_refused_after_another_run(capsys, tmp_path, monkeypatch):
    # Was: every run without run.output wrote runs/default.npz, so a second config was
    # refused ("exists from a run with other parameters").
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", *TINY]) == 0
    assert main(["simulate", "run.seed=3", *TINY]) == 0
    out = capsys.readouterr().out
    written = re.findall(r"wrote (\S+)", out)
    assert len(written) == 2 and written[0] != written[1]


def test_help_names_the_default_output(capsys):
    with pytest.raises(SystemExit):
        main(["simulate", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "runs/default.npz" in text and "runs/<" in text
