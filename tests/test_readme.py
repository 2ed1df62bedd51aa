"""Every Python block of the README runs, in order, in a scratch folder."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"```python\n(.*?)\n```", re.DOTALL)


def test_every_readme_python_block_runs(tmp_path, monkeypatch, capsys):
    blocks = BLOCK.findall(README.read_text())
    assert len(blocks) >= 3  # the simulator, the env and the training snippet
    monkeypatch.chdir(tmp_path)
    for k, code in enumerate(blocks):
        namespace: dict = {"__name__": f"readme_block_{k}"}
        exec(compile(code, f"{README}:block{k}", "exec"), namespace)  # noqa: S102
    assert (tmp_path / "ppo_flock.zip").exists()
    assert capsys.readouterr().out.strip()


def test_the_install_section_names_the_extras_pyproject_defines():
    text = README.read_text()
    section = text[text.index("## Install") : text.index("\n## ", text.index("## Install") + 3)]
    named = set(re.findall(r'pip install -e "\.\[(\w+)\]"', section))
    toml = (README.parent / "pyproject.toml").read_text()
    table = toml[toml.index("[project.optional-dependencies]") :].split("\n[", 1)[0]
    extras = set(re.findall(r"^(\w+) = \[", table, re.M))  # (tomllib needs Python 3.11)
    assert named == extras  # every extra documented, none invented
    assert "pip install -e .  " in section  # the core install


# The user's guide pages that took the README's examples when it became a short guide
# (issue #28): their Python blocks run as the README's did. docs/recipes.md has its own test.
GUIDE_PAGES = ["simulator.md", "environment.md", "training.md", "evaluation.md", "sweeps.md"]
STUDIES = ["index.md"] + sorted(
    p.relative_to(README.parent / "docs" / "studies").as_posix()
    for p in (README.parent / "docs" / "studies").glob("*/README.md")
)
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


@pytest.mark.parametrize("page", GUIDE_PAGES)
def test_every_python_block_of_a_guide_page_runs(page, tmp_path, monkeypatch):
    path = README.parent / "docs" / page
    monkeypatch.chdir(tmp_path)
    for k, code in enumerate(BLOCK.findall(path.read_text())):
        namespace: dict = {"__name__": f"docs_{path.stem}_block_{k}"}
        exec(compile(code, f"{path}:block{k}", "exec"), namespace)  # noqa: S102


@pytest.mark.parametrize(
    "page",
    ["README.md", *(f"docs/{p}" for p in GUIDE_PAGES), "docs/architecture.md"]
    + [f"docs/studies/{p}" for p in STUDIES],
)
def test_relative_links_of_the_guide_point_at_files(page):
    path = README.parent / page
    for target in LINK.findall(path.read_text()):
        if "://" in target:
            continue
        assert (path.parent / target).exists(), f"{page}: broken link {target}"
