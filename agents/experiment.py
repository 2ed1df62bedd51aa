r"""Does learning find marginal control? One config, one command (``flockenv experiment``).

Runs, in order, under the env's default reward:

1. ``train``: PPO with one shared policy across flock sizes (:mod:`agents.train`);
2. ``search``: CMA-ES searches of parametric speed laws, one per config listed
   (:mod:`agents.search`: the polynomial family ``sum_k c_k v (v0^2 - v^2)^k``
   and a small MLP of the bird's own speed);
3. ``analyze``: :mod:`agents.analyze` on the PPO model and every searched law,
   beside the baselines: the probed force ``f(v)``, the marginality index, the
   AIC/BIC model choice, and evaluation at flock sizes not used in training.

Config (``configs/experiment/default.yaml``)::

    output: runs/experiment/default
    train:   {config: configs/train/default.yaml, overrides: [...]}
    search:  [{name: poly, config: configs/search/default.yaml, overrides: [...]}, ...]
    analyze: {config: configs/analyze/default.yaml, overrides: [...]}

Every stage writes under ``output/<stage>/`` and is resumable: a rerun skips
finished stages (each stage's own resume logic) and continues an interrupted
one. ``--stages train,search`` runs a subset. The analysis JSON
(``output/analysis/analysis.json``) and figures are the experiment's answer;
``output/experiment.json`` records, per stage, the wall time of the last invocation and
the total over invocations, and the code version.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from flockenv.config import (
    ConfigError,
    add_deprecated_aliases,
    dataclass_from_dict,
    load_yaml_mapping,
    parse_overrides,
    resolve_config,
)
from flockenv.io import check_writable_dir, json_safe, write_atomic
from flockenv.provenance import code_version

ROOT = Path(__file__).resolve().parents[1]
#: The default config as the docs name it (:func:`~flockenv.config.resolve_config`).
DEFAULT_CONFIG_NAME = "configs/experiment/default.yaml"
#: The checkout's copy (absent in a wheel install: load through ``resolve_config``).
DEFAULT_CONFIG = ROOT / DEFAULT_CONFIG_NAME
STAGES = ("train", "search", "analyze")


@dataclass(frozen=True)
class StageSpec:
    """One stage: a config file of that stage's tool plus ``key=value`` overrides."""

    config: str | None = None
    overrides: tuple = ()
    name: str = ""


@dataclass(frozen=True)
class ExperimentConfig:
    """The experiment (see the module docstring)."""

    output: str = "runs/experiment/default"
    train: StageSpec = field(default_factory=StageSpec)
    search: tuple = ()
    analyze: StageSpec = field(default_factory=StageSpec)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> ExperimentConfig:
        """Build from a mapping; unknown keys raise ConfigError naming them."""
        data = dict(data)

        def stage(value: Any, where: str) -> StageSpec:
            if not isinstance(value, Mapping):
                raise ConfigError(f"{where}: expected a mapping, got {type(value).__name__}")
            v = dict(value)
            v["overrides"] = tuple(str(x) for x in v.get("overrides") or ())
            try:
                return dataclass_from_dict(StageSpec, v)
            except ConfigError as exc:
                raise ConfigError(f"{where}: {exc}") from None

        if "train" in data:
            data["train"] = stage(data["train"], "train")
        if "analyze" in data:
            data["analyze"] = stage(data["analyze"], "analyze")
        if "search" in data:
            items = data["search"] or []
            specs = tuple(stage(s, f"search[{i}]") for i, s in enumerate(items))
            names = [s.name for s in specs]
            if any(not n for n in names) or len(set(names)) != len(names):
                raise ConfigError(f"search: every entry needs a distinct name, got {names}")
            data["search"] = specs
        return dataclass_from_dict(cls, data)

    def stage_dir(self, *parts: str) -> Path:
        """``output/<parts>``."""
        return Path(self.output).joinpath(*parts)


def load_config(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> ExperimentConfig:
    """Read the experiment YAML (top-level ``key=value`` overrides: ``output=...``).

    ``path`` goes through :func:`~flockenv.config.resolve_config` (``None``:
    :data:`DEFAULT_CONFIG_NAME`), as do the stages' config paths when they run.
    """
    data = load_yaml_mapping(resolve_config(DEFAULT_CONFIG_NAME if path is None else path))
    data.update(parse_overrides(overrides))
    return ExperimentConfig.from_dict(data)


def _resolve(path: str | Path | None) -> str | None:
    """A stage's config path (``configs/train/default.yaml``) through ``resolve_config``."""
    return None if path is None else str(resolve_config(path))


@contextlib.contextmanager
def _stage_errors(stage: str, errors: tuple[type[BaseException], ...]) -> Iterator[None]:
    """Turn a stage's input errors into the ``RuntimeError`` that fails the experiment."""
    try:
        yield
    except errors as exc:
        kind = "configuration error" if isinstance(exc, ConfigError | OSError) else "error"
        raise RuntimeError(f"stage {stage!r} failed: {kind}: {exc}") from exc


def run(cfg: ExperimentConfig, stages: Sequence[str] = STAGES, quiet: bool = False) -> Path:
    """Run the stages; returns ``output/analysis/analysis.json``.

    Each stage calls its tool's function (:func:`agents.train.run.train`,
    :func:`agents.search.run_search`, :func:`agents.analyze.run`) with the stage's
    config file and overrides, its output folder under ``cfg.output`` and progress bars
    unless ``quiet``; the tools' reports are printed as their commands print them
    (``quiet``: one line per stage instead).

    Raises:
        RuntimeError: a stage failed on its input (bad config, unreadable file, a
            controller that cannot be loaded); the message names the stage.
    """
    from agents import analyze, search
    from agents.train import config as train_config
    from agents.train import run as train_run

    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    log_path = out / "experiment.json"
    log = json.loads(log_path.read_text()) if log_path.exists() else {"stages": {}}
    progress = not quiet

    def say(stage: str, report: str, path: Path, wall: float) -> None:
        # --quiet: one line per stage; otherwise the tool's report, as its command prints it.
        print(f"experiment: {stage} done in {wall:.1f} s: {path}" if quiet else report)

    def done(stage: str, t0: float) -> None:
        wall = time.perf_counter() - t0
        total = log["stages"].get(stage, {}).get("wall_time_total", 0.0) + wall
        # wall_time: this invocation (a finished stage rerun takes ~0 s); the total sums all.
        log["stages"][stage] = {
            "wall_time": wall,
            "wall_time_total": total,
            "finished": time.time(),
        }
        log["config"] = json_safe(asdict(cfg))
        log["code_version"] = code_version()
        write_atomic(log_path, json.dumps(log, indent=2) + "\n")

    model_dir = cfg.stage_dir("train")
    if "train" in stages:
        t0 = time.perf_counter()
        with _stage_errors("train", (ConfigError,)):
            tcfg = train_config.load_config(
                _resolve(cfg.train.config), [*cfg.train.overrides, f"output={model_dir}"]
            )
            model = train_run.train(tcfg, progress=progress)
        say("train", train_run.report(model), model, time.perf_counter() - t0)
        done("train", t0)
    law_paths = []
    for spec in cfg.search:
        sdir = cfg.stage_dir("search", spec.name)
        law_paths.append(sdir / "best_law.json")
        if "search" in stages:
            t0 = time.perf_counter()
            with _stage_errors(f"search:{spec.name}", (ConfigError, OSError)):
                scfg = search.load_config(
                    _resolve(spec.config or search.DEFAULT_CONFIG),
                    [*spec.overrides, f"output={sdir}"],
                )
                summary = search.run_search(scfg, progress=progress)
            report = search.format_report(summary, sdir)
            say(f"search:{spec.name}", report, sdir, time.perf_counter() - t0)
            done(f"search:{spec.name}", t0)
    adir = cfg.stage_dir("analysis")
    if "analyze" in stages:
        t0 = time.perf_counter()
        specs = []
        if (model_dir / "model.zip").exists():
            specs.append(str(model_dir))
        specs += [str(p) for p in law_paths if p.exists()]
        if not specs:
            raise RuntimeError("experiment: nothing to analyse (no model.zip, no best_law.json)")
        with _stage_errors("analyze", (ConfigError, OSError, ValueError)):
            acfg = analyze.load_config(
                _resolve(cfg.analyze.config or analyze.DEFAULT_CONFIG), cfg.analyze.overrides
            )
            result = analyze.run(
                specs,
                acfg,
                out=adir,
                json_path=adir / "analysis.json",
                plot_path=adir / "force.png",
                progress=progress,
            )
        wrote = ", ".join(str(p) for p in result.paths.values())
        say("analyze", f"{result.report.rstrip()}\n\nwrote {wrote}", adir, time.perf_counter() - t0)
        done("analyze", t0)
    return adir / "analysis.json"


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``flockenv experiment``."""
    p = argparse.ArgumentParser(prog="flockenv experiment", description=__doc__.split("\n\n")[0])
    p.add_argument("config", nargs="?", default=None, help=f"YAML (default {DEFAULT_CONFIG_NAME})")
    p.add_argument("overrides", nargs="*", help="top-level key=value (output=runs/x)")
    p.add_argument("--out", help="output folder (overrides output=)")
    p.add_argument("--stages", default=",".join(STAGES), help="comma list of stages to run")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    add_deprecated_aliases(p)  # --output
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """``flockenv experiment [CONFIG] [output=DIR] [--out DIR] [--stages ...] [--quiet]``.

    Returns:
        0 when the stages ran, 1 when one failed, 2 for a bad config, 130 when SIGINT or
        SIGTERM stopped the training stage (after its checkpoint: rerun to resume).
    """
    from agents.train.run import EXIT_INTERRUPTED, TrainInterrupted

    args = build_parser().parse_args(argv)
    if args.config is not None and "=" in args.config and not Path(args.config).exists():
        args.overrides.insert(0, args.config)
        args.config = None
    stages = [s.strip() for s in args.stages.split(",") if s.strip()]
    bad = sorted(set(stages) - set(STAGES))
    if bad:
        print(f"flockenv experiment: unknown stage(s) {bad}; choose from {STAGES}", file=sys.stderr)
        return 2
    try:
        overrides = list(args.overrides) + ([f"output={args.out}"] if args.out else [])
        cfg = load_config(args.config, overrides)
        check_writable_dir(cfg.output, "output (the experiment folder)")
        path = run(cfg, stages, quiet=args.quiet)
    except ConfigError as exc:
        print(f"flockenv experiment: configuration error: {exc}", file=sys.stderr)
        return 2
    except TrainInterrupted as exc:
        print(f"flockenv experiment: stage 'train' {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except RuntimeError as exc:  # a stage failed (the message names it): exit 1
        print(f"flockenv experiment: {exc}", file=sys.stderr)
        return 1
    if "analyze" in stages:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
