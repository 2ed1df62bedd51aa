"""Every Python block of the README runs, in order, in a scratch folder."""

import re
from pathlib import Path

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
