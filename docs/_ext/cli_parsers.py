"""The argparse parser of every ``flockenv`` command, for sphinx-argparse (docs/cli.md).

Each command module builds its parser with ``build_parser()`` (``_parser()`` in
``baselines.evaluate``); ``flockenv cache`` builds its inside ``main``, so
:func:`cache` takes it from there by stopping ``main`` at ``parse_args``. The modules
come from :data:`flockenv.cli.DELEGATED`, so a new command without a page fails
``tests/test_docs_site.py``.
"""

from __future__ import annotations

import argparse
import importlib
from unittest import mock

from flockenv.cli import DELEGATED


class _Parsed(Exception):
    def __init__(self, parser: argparse.ArgumentParser) -> None:
        super().__init__(parser.prog)
        self.parser = parser


def parser_of(command: str) -> argparse.ArgumentParser:
    """The parser of ``flockenv <command>`` (``simulate``: the top-level parser's)."""
    if command == "simulate":
        from flockenv.cli import build_parser

        top = build_parser()
        sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
        return sub.choices["simulate"]
    module = importlib.import_module(DELEGATED[command])
    for name in ("build_parser", "_parser"):
        if hasattr(module, name):
            return getattr(module, name)()

    def stop(self: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
        raise _Parsed(self)

    with mock.patch.object(argparse.ArgumentParser, "parse_args", stop):
        try:
            module.main([])
        except _Parsed as parsed:
            return parsed.parser
    raise RuntimeError(f"no parser found for flockenv {command}")  # pragma: no cover


def top() -> argparse.ArgumentParser:
    """The top-level ``flockenv`` parser (global flags and the command list)."""
    from flockenv.cli import build_parser

    return build_parser()


def simulate() -> argparse.ArgumentParser:
    """``flockenv simulate``."""
    return parser_of("simulate")


def _make(command: str):
    def get() -> argparse.ArgumentParser:
        return parser_of(command)

    get.__doc__ = f"``flockenv {command}``."
    return get


for _command in DELEGATED:
    globals()[_command.replace("-", "_")] = _make(_command)
