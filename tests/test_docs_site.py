"""The documentation site: every command has a CLI reference entry.

The build itself (every warning an error) is ``make docs``, which CI runs after the tests.
"""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_cli_page_has_every_command():
    from flockenv.cli import DELEGATED

    text = (ROOT / "docs" / "cli.md").read_text()
    for command in ["simulate", *DELEGATED]:
        assert f":prog: flockenv {command}\n" in text, command
