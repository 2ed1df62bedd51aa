"""Command line: ``flockenv [--debug] [--version] simulate | sweep | reproduce | evaluate ...``.

Errors in the input end a command with one line on stderr, ``flockenv <command>:
<message>``, and exit code 2: an invalid configuration
(:class:`~flockenv.config.ConfigError`, malformed YAML), a missing file, an output
path that cannot be written, an optional package that is not installed (the message
names the extra to install, e.g. ``pip install 'flockenv[train]'``). ``--debug``
(before the command) or ``FLOCKENV_DEBUG=1`` prints the traceback too. Any other
exception is a bug and shows its traceback.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType

#: Subcommands that own their parsers (and their --help): command -> module with ``main``.
#: The names are what the docs read (``docs/_ext/cli_parsers.py``); the dispatch imports
#: each module plainly in its loader (``_LOADERS``), so the import graph of
#: ``tests/test_layers.py`` sees every edge, and a test checks the two agree.
DELEGATED = {
    "sweep": "flockenv.sweep.cli",
    "reproduce": "flockenv.paper.reproduce",
    "evaluate": "baselines.evaluate",
    "train": "agents.train",
    "search-law": "agents.search",
    "search-es": "agents.es",
    "analyze": "agents.analyze",
    "frontier": "agents.frontier",
    "experiment": "agents.experiment",
    "cache": "flockenv.cache",
}

#: Optional packages (top-level import name) -> the extra of ``pyproject.toml`` with them.
EXTRAS = {
    "torch": "train",
    "stable_baselines3": "train",
    "tensorboard": "train",
    "cma": "train",
    "ray": "distributed",
    "imageio": "gif",
    "freud": "bench",
    "vmas": "bench",
    "supersuit": "bench",
}

_GLOBAL_FLAGS = ("--debug", "--version")

_DESCRIPTION = """\
flockenv: simulate 3D flocks, sweep, reproduce the paper, evaluate, train, search, analyze.

An error in the input (a bad config value, malformed YAML, a missing file, an output
that cannot be written, an optional package not installed) ends a command with one
line on stderr, "flockenv <command>: <message>", and exit code 2. --debug (before the
command) or FLOCKENV_DEBUG=1 prints the traceback too. Progress bars are drawn only
when stderr is a terminal (FLOCKENV_PROGRESS=1 forces them, FLOCKENV_PROGRESS=0 hides
them)."""


def version_text() -> str:
    """``flockenv <version>`` plus ``(git <commit>)`` in a git checkout."""
    from flockenv.provenance import code_version

    v = code_version()
    return f"flockenv {v['flockenv']}" + (f" (git {v['git']})" if "git" in v else "")


def user_error_message(exc: BaseException) -> str | None:
    """The one-line message of an error in the user's input, or ``None`` for a bug.

    User errors: :class:`~flockenv.config.ConfigError`, malformed YAML, ``OSError``
    (missing file, folder where a file is expected, permission denied, disk full) and
    an ``ImportError`` of an optional package (:data:`EXTRAS`).
    """
    from flockenv.config import ConfigError

    if isinstance(exc, ConfigError):
        return f"configuration error: {exc}"
    if isinstance(exc, ImportError):
        root = (exc.name or "").split(".")[0]
        if root in EXTRAS:
            extra = EXTRAS[root]
            return (
                f"this command needs the optional package {root!r}, which is not installed "
                f"({exc}); install the {extra!r} extra: pip install 'flockenv[{extra}]'"
            )
        return None
    if isinstance(exc, OSError):
        if exc.filename is None:
            return str(exc) or type(exc).__name__
        names = f"{exc.filename}" + (f" -> {exc.filename2}" if exc.filename2 else "")
        return f"{names}: {exc.strerror or exc}"
    yaml = sys.modules.get("yaml")
    if yaml is not None and isinstance(exc, yaml.YAMLError):
        from flockenv.config import _yaml_error_line

        return f"malformed YAML: {_yaml_error_line(exc)}"
    return None


def _split_global(argv: list[str]) -> tuple[set[str], list[str]]:
    """Top-level flags before the command (``--debug``, ``--version``) and the rest."""
    flags: set[str] = set()
    i = 0
    while i < len(argv) and argv[i] in _GLOBAL_FLAGS:
        flags.add(argv[i])
        i += 1
    return flags, argv[i:]


def _simulate(args: argparse.Namespace) -> int:
    from flockenv.config import resolve_config
    from flockenv.simulate import RunInterrupted, load_result, load_run_configs, simulate, summarize

    config = None if args.config is None else resolve_config(args.config)
    sim_cfg, run_cfg = load_run_configs(config, args.overrides)
    if args.out:
        from dataclasses import replace

        run_cfg = replace(run_cfg, output=args.out)
    out = Path(run_cfg.output)
    # simulate() returns a finished output of the same config and code untouched (one
    # computed by other code it recomputes): skipped when the file is the same after.
    before = out.stat().st_mtime_ns if out.is_file() and not args.overwrite else None
    try:
        path = simulate(
            sim_cfg,
            run_cfg,
            progress=not args.quiet,
            resume=not args.restart,
            overwrite=args.overwrite,
        )
    except RunInterrupted as exc:
        print(f"flockenv simulate: {exc}", file=sys.stderr)
        return 130
    summary = summarize(load_result(path))
    if before is not None and path.stat().st_mtime_ns == before:
        print(f"{path} already holds this run: skipped (--overwrite recomputes it)")
    else:
        print(f"wrote {path}")
    print("  " + "  ".join(f"{k}={v:.4g}" for k, v in summary.items()))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser (``simulate``'s arguments; the others own their parsers)."""
    from flockenv.config import add_deprecated_aliases

    parser = argparse.ArgumentParser(
        prog="flockenv",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help="show the traceback of an input error (also FLOCKENV_DEBUG=1); before the command",
    )
    parser.add_argument(
        "--version", action="store_true", help="print the version (and git commit) and exit"
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser(
        "simulate",
        help="run one simulation from a YAML config",
        description=(
            "Run one simulation. Without run.output or --out the result goes to "
            "runs/default.npz for exactly the embedded default config, and to "
            "runs/<hash of the sim+run config>.npz for any other, so that different "
            "configs never share a file. A finished output of the same config is not "
            "recomputed (--overwrite does); an interrupted run resumes from its checkpoint."
        ),
    )
    p.add_argument(
        "config",
        nargs="?",
        default=None,
        help="YAML with sim:/run: sections (default: the embedded defaults)",
    )
    p.add_argument("overrides", nargs="*", help="key=value overrides (sim.T=0.02, run.steps=100)")
    p.add_argument(
        "--out",
        help="output .npz path (overrides run.output; default runs/default.npz for the "
        "embedded default config, runs/<config hash>.npz otherwise)",
    )
    p.add_argument(
        "--restart", action="store_true", help="start again, ignoring an existing checkpoint"
    )
    p.add_argument("--overwrite", action="store_true", help="recompute even if the output exists")
    p.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (there is none either when stderr is not a terminal, "
        "unless FLOCKENV_PROGRESS=1)",
    )
    p.add_argument("--threads", type=int, help="numba threads (default: all cores)")
    add_deprecated_aliases(p)  # --output, --no-resume
    sub.add_parser("sweep", help="run a parameter grid into a result store: flockenv sweep CONFIG")
    sub.add_parser(
        "reproduce", help="reproduce the paper's Fig. 3/4: flockenv reproduce fig3 --scale quick"
    )
    sub.add_parser(
        "evaluate",
        help="rank the baseline speed controllers: flockenv evaluate [configs/eval/baselines.yaml]",
    )
    sub.add_parser("train", help="train a shared PPO speed controller: flockenv train CONFIG")
    sub.add_parser(
        "search-law", help="CMA-ES search of a parametric speed law: flockenv search-law CONFIG"
    )
    sub.add_parser(
        "search-es",
        help="group-level CMA-ES scored by the task's evaluation: flockenv search-es CONFIG",
    )
    sub.add_parser(
        "analyze",
        help="is a controller marginal? flockenv analyze MODEL_OR_LAW (or baseline:linear:g=0.01)",
    )
    sub.add_parser(
        "frontier",
        help="correlation vs control of law families: flockenv frontier CONFIG",
    )
    sub.add_parser(
        "experiment",
        help="train PPO + search laws + analyse both: flockenv experiment [CONFIG]",
    )
    sub.add_parser(
        "cache",
        help="list what flockenv has cached (stale entries marked): flockenv cache [clear]",
    )
    return parser


def check_own_package(package: ModuleType | str) -> None:
    """Raise ``ConfigError`` if the package ``package`` is not flockenv's own.

    ``baselines`` and ``agents`` are generic import names (OpenAI's ``baselines`` and
    PyPI's ``agents`` are common): a command that would silently run another project's
    code stops with a message naming the path instead.

    Args:
        package: the imported top-level package (what the command loaders pass), or
            its name, imported here.
    """
    from flockenv.config import ConfigError

    if isinstance(package, str):
        import importlib

        package = importlib.import_module(package)
    if not getattr(package, "FLOCKENV_PACKAGE", False):
        where = getattr(package, "__file__", None) or list(getattr(package, "__path__", []))
        raise ConfigError(
            f"the package {package.__name__!r} found at {where} is not flockenv's (another "
            f"project uses the name); install and run flockenv in its own virtual environment"
        )


# One loader per delegated command. The imports are plain statements, so the static
# import graph (tests/test_layers.py) sees each edge and checks its direction; they
# sit inside functions so that importing this module loads no command (torch, SB3).
# `baselines` and `agents` are checked for the flockenv marker before a submodule is
# imported: another project's package of that name would fail on the submodule with
# an ImportError that reads like a bug.


def _own_baselines() -> None:
    import baselines

    check_own_package(baselines)


def _own_agents() -> None:
    import agents

    check_own_package(agents)


def _load_sweep() -> ModuleType:
    from flockenv.sweep import cli

    return cli


def _load_reproduce() -> ModuleType:
    from flockenv.paper import reproduce

    return reproduce


def _load_evaluate() -> ModuleType:
    _own_baselines()
    from baselines import evaluate

    return evaluate


def _load_train() -> ModuleType:
    _own_agents()
    from agents import train

    return train


def _load_search_law() -> ModuleType:
    _own_agents()
    from agents import search

    return search


def _load_search_es() -> ModuleType:
    _own_agents()
    from agents import es

    return es


def _load_analyze() -> ModuleType:
    _own_agents()
    from agents import analyze

    return analyze


def _load_frontier() -> ModuleType:
    _own_agents()
    from agents import frontier

    return frontier


def _load_experiment() -> ModuleType:
    _own_agents()
    from agents import experiment

    return experiment


def _load_cache() -> ModuleType:
    from flockenv import cache

    return cache


#: Delegated command -> its loader (returns the module whose ``main(argv)`` runs it).
_LOADERS: dict[str, Callable[[], ModuleType]] = {
    "sweep": _load_sweep,
    "reproduce": _load_reproduce,
    "evaluate": _load_evaluate,
    "train": _load_train,
    "search-law": _load_search_law,
    "search-es": _load_search_es,
    "analyze": _load_analyze,
    "frontier": _load_frontier,
    "experiment": _load_experiment,
    "cache": _load_cache,
}


def _dispatch(argv: list[str]) -> int:
    if argv[:1] and argv[0] in _LOADERS:
        return int(_LOADERS[argv[0]]().main(argv[1:]) or 0)
    args = build_parser().parse_args(argv)
    if args.config is not None and "=" in args.config:
        # `flockenv simulate T=0.02` : an override, not a file.
        args.overrides.insert(0, args.config)
        args.config = None
    if getattr(args, "threads", None):
        import numba

        numba.set_num_threads(args.threads)
    os.environ.setdefault("PYTHONHASHSEED", "0")
    if args.command == "simulate":
        return _simulate(args)
    return 1  # pragma: no cover - argparse enforces the choices


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flockenv`` command (module docstring: errors and exit codes)."""
    flags, argv = _split_global(list(sys.argv[1:] if argv is None else argv))
    if "--version" in flags:
        print(version_text())
        return 0
    debug = "--debug" in flags or os.environ.get("FLOCKENV_DEBUG", "").strip() not in ("", "0")
    prog = f"flockenv {argv[0]}" if argv and not argv[0].startswith("-") else "flockenv"
    try:
        return _dispatch(argv)
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `flockenv ... | head`: the reader left; say nothing
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except (OSError, ValueError, AttributeError):  # pragma: no cover - no real stdout
            pass
        return 1
    except Exception as exc:
        message = user_error_message(exc)
        if message is None:
            raise
        if debug:
            traceback.print_exc()
        print(f"{prog}: {' '.join(message.split())}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
