"""Where configs and results live (issue #28: "studies carry their own configs and figures").

* ``configs/`` holds the user-facing defaults only: every YAML there is a command's default
  or is named in the user's guide (README, ``docs/*.md``, the commands' docstrings).
* Every study is a folder ``docs/studies/<name>/``: its page ``README.md``, the configs it
  ran in ``configs/``, its committed outputs in ``figures/``, nothing else; the page names
  each of its configs.
* The smoke configs that only the tests use are in ``tests/configs/``, each used by a test.
"""

from pathlib import Path

import pytest

from tests.test_packaged_configs import command_defaults

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
STUDIES = ROOT / "docs" / "studies"
FIXTURES = ROOT / "tests" / "configs"


def study_dirs() -> list[Path]:
    return sorted(p for p in STUDIES.iterdir() if p.is_dir())


def code_defaults() -> set[str]:
    """The configs the code reads when not given one, beyond the commands' own defaults."""
    from agents.es.actor import DEFAULT_TRAIN_CONFIG
    from agents.es.config import ESConfig

    return command_defaults() | {DEFAULT_TRAIN_CONFIG, ESConfig().eval_config}


def user_guide_text() -> str:
    """README, the guide's pages, the Makefile, CI and the commands' docstrings."""
    pages = [ROOT / "README.md", ROOT / "Makefile", ROOT / ".ci" / "run"]
    pages += sorted((ROOT / "docs").glob("*.md")) + sorted((ROOT / "docs").glob("envs/*.md"))
    pages += sorted((ROOT / "agents").glob("*/__init__.py"))
    pages += [ROOT / "baselines" / "evaluate" / "__init__.py", ROOT / "flockenv" / "cli.py"]
    return "\n".join(p.read_text() for p in pages if p.is_file())


def test_configs_holds_only_user_facing_defaults():
    defaults = code_defaults()
    guide = user_guide_text()
    stray = [
        rel
        for rel in (p.relative_to(ROOT).as_posix() for p in sorted(CONFIGS.rglob("*.yaml")))
        if rel not in defaults and rel not in guide
    ]
    assert not stray, (
        f"{stray}: neither a command's default nor named in the user's guide; a study's "
        "config goes in docs/studies/<name>/configs/, a test's in tests/configs/"
    )
    assert not [p for p in CONFIGS.rglob("*") if p.is_file() and p.suffix != ".yaml"]


def test_every_study_is_a_folder_with_its_page_configs_and_figures():
    assert not (ROOT / "docs" / "figures").exists(), "figures belong to the study that made them"
    loose = sorted(p.name for p in STUDIES.iterdir() if p.is_file() and p.name != "index.md")
    assert not loose, f"docs/studies/{loose}: a study is a folder docs/studies/<name>/README.md"
    index = (STUDIES / "index.md").read_text()
    assert study_dirs()
    for study in study_dirs():
        assert (study / "README.md").is_file(), f"{study.name}: no README.md"
        allowed = ("README.md", "configs", "figures")
        extra = sorted(p.name for p in study.iterdir() if p.name not in allowed)
        assert not extra, f"{study.name}: {extra} (only README.md, configs/, figures/)"
        assert f"{study.name}/README" in index, f"{study.name}: not in the studies' toctree"


@pytest.mark.parametrize("study", [p.name for p in study_dirs()])
def test_a_study_page_names_each_of_its_configs(study):
    page = (STUDIES / study / "README.md").read_text()
    configs = sorted((STUDIES / study / "configs").rglob("*.yaml"))
    missing = [p.relative_to(STUDIES).as_posix() for p in configs if p.name not in page]
    assert not missing, f"not named in docs/studies/{study}/README.md: {missing}"


def test_every_test_fixture_config_is_used_by_a_test():
    tests = "\n".join(p.read_text() for p in sorted((ROOT / "tests").rglob("*.py")))
    tests += "\n".join(p.read_text() for p in sorted(FIXTURES.rglob("*.yaml")))
    fixtures = sorted(FIXTURES.rglob("*.yaml"))
    assert fixtures
    for path in fixtures:
        sub, name = path.parent.name, path.name
        spelled = (f"tests/configs/{sub}/{name}", f'"configs" / "{sub}" / "{name}"')
        assert any(s in tests for s in spelled), f"{path.relative_to(ROOT)}: no test uses it"


def test_the_moved_configs_left_configs():
    from flockenv.config import MOVED_CONFIGS

    for old, new in MOVED_CONFIGS.items():
        assert not (ROOT / old).exists(), f"{old} is back: {new} replaced it"
        assert (ROOT / new).is_file(), new
