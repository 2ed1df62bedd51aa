"""The default configs ship inside the package; every command finds them via resolve_config."""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import flockenv.config as fc
from flockenv.config import ConfigError, resolve_config

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"


def _pyproject():
    tomllib = pytest.importorskip("tomllib")
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def command_defaults() -> set[str]:
    """Every config a command reads when not given one, as the docs name it."""
    from agents import analyze, experiment, frontier, search
    from agents.analyze.config import DEFAULT_CONFIG as ANALYZE_MODULE_DEFAULT
    from agents.frontier.config import DEFAULT_CONFIG as FRONTIER_MODULE_DEFAULT
    from agents.search.config import DEFAULT_CONFIG as SEARCH_MODULE_DEFAULT
    from agents.train import config as train_config
    from baselines.evaluate.config import DEFAULT_CONFIG as EVAL_DEFAULT
    from flockenv.paper.reproduce import SCALES

    names = {
        train_config.DEFAULT_CONFIG_NAME,
        experiment.DEFAULT_CONFIG_NAME,
        search.DEFAULT_CONFIG_NAME,
        analyze.DEFAULT_CONFIG_NAME,
        frontier.EXAMPLE_CONFIG,
        *(f"configs/paper/{scale}.yaml" for scale in SCALES),
    }
    for absolute in (EVAL_DEFAULT, SEARCH_MODULE_DEFAULT, ANALYZE_MODULE_DEFAULT):
        names.add(Path(absolute).resolve().relative_to(ROOT).as_posix())
    names.add(Path(FRONTIER_MODULE_DEFAULT).resolve().relative_to(ROOT).as_posix())
    # The stages of the shipped experiments name configs too.
    for path in CONFIGS.joinpath("experiment").glob("*.yaml"):
        data = fc.load_yaml_mapping(path)
        stages = [data.get("train") or {}, data.get("analyze") or {}, *(data.get("search") or [])]
        names |= {s["config"] for s in stages if s.get("config")}
    return names


def test_every_default_exists_in_configs():
    names = command_defaults()
    assert "configs/eval/baselines.yaml" in names and "configs/train/default.yaml" in names
    for name in names:
        assert name.startswith("configs/") and (ROOT / name).is_file(), name


def test_package_data_holds_every_default():
    tool = _pyproject()
    assert tool["package-dir"]["flockenv.configs"] == "configs"
    shipped = {
        p.relative_to(CONFIGS).as_posix()
        for pattern in tool["package-data"]["flockenv.configs"]
        for p in CONFIGS.glob(pattern)
    }
    missing = sorted(n for n in command_defaults() if n.removeprefix("configs/") not in shipped)
    assert not missing, f"add to [tool.setuptools.package-data] flockenv.configs: {missing}"
    # Every YAML of configs/ ships (the docs name most of them).
    assert shipped == {p.relative_to(CONFIGS).as_posix() for p in CONFIGS.rglob("*.yaml")}


def test_listed_packages_are_the_trees():
    from setuptools import find_packages

    tool = _pyproject()
    code = set(find_packages(where=str(ROOT), include=["flockenv*", "baselines*", "agents*"]))
    data = {"flockenv.configs"} | {
        f"flockenv.configs.{d.name}" for d in CONFIGS.iterdir() if list(d.glob("*.yaml"))
    }
    listed = set(tool["packages"])
    assert not code - listed, f"add to [tool.setuptools] packages: {sorted(code - listed)}"
    assert not data - listed, f"add to [tool.setuptools] packages: {sorted(data - listed)}"
    assert not listed - code - data, f"not in the tree: {sorted(listed - code - data)}"


# ------------------------------------------------------------------------- resolve_config
def test_checkout_configs_are_shipped_dirs():
    assert CONFIGS.resolve() in [d.resolve() for d in fc.shipped_configs_dirs()]


def test_cwd_file_wins(tmp_path, monkeypatch):
    mine = tmp_path / "configs" / "eval" / "flock_v1.yaml"
    mine.parent.mkdir(parents=True)
    mine.write_text("workers: 1\n")
    monkeypatch.chdir(tmp_path)
    assert resolve_config("configs/eval/flock_v1.yaml") == Path("configs/eval/flock_v1.yaml")
    assert resolve_config(mine) == mine


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """A wheel install's view: the shipped copy elsewhere, the cwd without configs/."""
    shipped = tmp_path / "site-packages" / "flockenv" / "configs"
    shutil.copytree(CONFIGS, shipped)
    monkeypatch.setattr(fc, "shipped_configs_dirs", lambda: [shipped])
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    return shipped


def test_falls_back_to_the_shipped_copy(installed):
    want = installed / "eval" / "flock_v1.yaml"
    assert resolve_config("configs/eval/flock_v1.yaml") == want
    assert resolve_config("eval/flock_v1.yaml") == want


def test_absolute_default_of_a_wheel_install_is_found(tmp_path, monkeypatch):
    # In a wheel install a module's ROOT / "configs" / ... is site-packages/configs/...,
    # which does not exist: it is looked up among the shipped configs.
    fake_repo_configs = tmp_path / "configs"
    monkeypatch.setattr(fc, "__file__", str(tmp_path / "flockenv" / "config.py"))
    shipped = tmp_path / "flockenv" / "configs"
    shutil.copytree(CONFIGS / "eval", shipped / "eval")
    monkeypatch.setattr(fc, "shipped_configs_dirs", lambda: [shipped])
    got = resolve_config(fake_repo_configs / "eval" / "baselines.yaml")
    assert got == shipped / "eval" / "baselines.yaml"


def test_missing_names_the_path_and_where_it_looked(installed):
    with pytest.raises(ConfigError) as exc:
        resolve_config("configs/eval/nope.yaml")
    msg = str(exc.value)
    assert "'configs/eval/nope.yaml'" in msg and "No such file" in msg
    assert str(Path.cwd() / "configs" / "eval" / "nope.yaml") in msg
    assert str(installed / "eval" / "nope.yaml") in msg
    with pytest.raises(ConfigError, match="not found"):
        resolve_config(Path.cwd() / "elsewhere.yaml")


def test_command_defaults_go_through_resolve_config(installed):
    # Edited shipped copies: a default read from them shows the edit.
    (installed / "train" / "default.yaml").write_text(
        (CONFIGS / "train" / "default.yaml").read_text() + "\nseed: 99\n"
    )
    (installed / "experiment" / "default.yaml").write_text(
        (CONFIGS / "experiment" / "default.yaml").read_text() + "\noutput: from-the-copy\n"
    )
    from agents import analyze, experiment, search
    from agents.train import config as train_config
    from flockenv.paper.reproduce import default_config

    assert train_config.load_config().seed == 99
    assert experiment.load_config().output == "from-the-copy"
    assert train_config.load_config("configs/train/smoke.yaml").output == "runs/train/smoke"
    assert default_config("quick") == installed / "paper" / "quick.yaml"
    search_default = search.build_parser().parse_intermixed_args([]).config
    analyze_default = analyze.build_parser().parse_intermixed_args(["baseline:zero"]).config
    assert resolve_config(search_default) == installed / "search" / "default.yaml"
    assert resolve_config(analyze_default) == installed / "analyze" / "default.yaml"
    # An experiment's stage configs too.
    assert experiment._resolve("configs/train/smoke.yaml") == str(
        installed / "train" / "smoke.yaml"
    )


def test_train_cli_reads_the_shipped_copy(installed, capsys):
    from flockenv.cli import main

    (installed / "train" / "smoke.yaml").write_text("bogus_key: 1\n")
    assert main(["train", "configs/train/smoke.yaml", "--quiet"]) == 2
    assert "bogus_key" in capsys.readouterr().err


# ------------------------------------------------------------------ a real wheel install
def test_wheel_ships_the_configs_and_a_plain_install_resolves_them(tmp_path):
    # Built from a copy of the checkout (the build writes build/ next to pyproject.toml).
    listed = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True
    )
    if listed.returncode != 0:
        pytest.skip("not a git checkout")
    files = listed.stdout.splitlines()
    src = tmp_path / "src"
    for name in files:
        if (ROOT / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, src / name)
    whl = tmp_path / "whl"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation"]
        + ["-w", str(whl), str(src)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = whl.glob("*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in command_defaults():
        assert f"flockenv/{name}" in names, name
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = next((venv / "lib").glob("python*/site-packages"))
    with zipfile.ZipFile(wheel) as zf:  # what pip install --no-deps puts in site-packages
        zf.extractall(site)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = (
        "from flockenv.config import resolve_config; "
        "print(resolve_config('configs/eval/flock_v1.yaml'))"
    )
    out = subprocess.run(
        [str(venv / "bin" / "python"), "-c", code],
        cwd=elsewhere,
        capture_output=True,
        text=True,
        check=True,
        env={"PATH": "/usr/bin:/bin"},
    ).stdout.strip()
    assert out == str(site / "flockenv" / "configs" / "eval" / "flock_v1.yaml")


def test_a_moved_config_names_its_new_place(installed):
    # Issue #28 moved the studies' configs to docs/studies/<name>/configs/ and the tests'
    # smoke configs to tests/configs/: an old path says where the file is now.
    for old in ("configs/es/flock_v1_poly.yaml", "es/flock_v1_poly.yaml"):
        with pytest.raises(ConfigError) as exc:
            resolve_config(old)
        msg = str(exc.value)
        assert f"{old!r} not found" in msg
        assert "moved to docs/studies/learning/configs/es/flock_v1_poly.yaml" in msg
    with pytest.raises(ConfigError, match="moved to tests/configs/eval/quick.yaml"):
        resolve_config(ROOT / "configs" / "eval" / "quick.yaml")
    # Not moved: the plain message.
    with pytest.raises(ConfigError, match=r"not found \(No such file\)"):
        resolve_config("configs/es/flock_v1_nope.yaml")


def test_moved_configs_resolve_at_their_new_place_from_the_checkout(monkeypatch):
    from flockenv.config import MOVED_CONFIGS

    monkeypatch.chdir(ROOT)
    for new in MOVED_CONFIGS.values():
        assert resolve_config(new) == Path(new)
