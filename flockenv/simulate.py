"""The ``flockenv simulate`` job: run a flock, record observables, checkpoint, resume.

A run is described by a YAML file with two sections::

    sim:            # SimConfig keys (flockenv.sim.SimConfig)
      L: 16
      control: marginal
    run:            # RunConfig keys (below)
      seed: 0
      steps: 20000

Overrides are ``key=value`` strings; a bare key goes to ``sim`` if it is a
:class:`~flockenv.sim.SimConfig` field, else to ``run``; ``sim.T=0.02`` and
``run.steps=100`` are explicit.

Output: one ``.npz`` file (``RunConfig.output``) that describes itself. Without a
``run.output`` (nor ``--out``), :func:`load_run_configs` names it after the config:
``runs/default.npz`` for exactly the embedded default run (:data:`DEFAULT_CONFIG`, what
``make demo`` runs), ``runs/<12 hex digits of the SHA-256 of the sim+run config>.npz``
for any other (:func:`default_output`), so runs of different configs never collide. Its
``meta`` entry is a JSON string with the format name, both configs, the code
version (package version and git commit), the code key (``code``:
:func:`flockenv.provenance.code_key` ``("simulate")``, a digest of the engine's and
observables' sources) and a description with units of every array; the arrays are
the time series sampled every ``sample_every`` steps
(``t, s, phi, xi, r0, nn_mean, nn_hist, speed_std``), ``C(r)`` and the
single-bird speed histogram every ``corr_every`` steps, and the final ``pos``,
``vel`` and ``box`` (so the file can seed ``init=snapshot`` runs). Read it with
:func:`load_result`.

Checkpoints (``<output>.ckpt.npz``, written atomically every
``checkpoint_every`` steps and on SIGINT/SIGTERM) hold the simulation state and
the series so far. Rerunning the same command resumes from the checkpoint and
produces arrays identical to an uninterrupted run: the noise is a function of
the step counter (:mod:`flockenv.sim.rng`) and neighbour lists do not change
the arithmetic. A finished output is not recomputed unless ``overwrite``, or unless
it was computed by other code (its ``code`` is not the present one): such an output,
or a checkpoint of such a run, is never served or continued; the run is computed
afresh (a line on stderr says so) and replaces it.
"""

from __future__ import annotations

import hashlib
import json
import math
import signal
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from flockenv.config import ConfigError, dataclass_from_dict, field_names, load_yaml_mapping
from flockenv.io import (
    check_readable_file,
    check_writable_file,
    progress_enabled,
    remove_stale_temps,
    savez_atomic,
)
from flockenv.observables.correlation import SpeedCorrelation
from flockenv.observables.order import neighbour_count_distribution, polarization
from flockenv.provenance import code_key, code_version
from flockenv.sim import SimConfig, SimState, Simulation

FORMAT = "flockenv-simulate/1"

ARRAY_DOCS = {
    "t": "time of each sample (time units; t = step * dt, counted from the start of production)",
    "step": "global step counter of each sample (includes thermalisation)",
    "s": "group mean speed s = mean_i |v_i| (length/time)",
    "phi": "polarization |mean_i v_i/|v_i|| (dimensionless)",
    "xi": "correlation length of eq. (17) (length; sparse bins skipped, run.min_pairs_per_bird)",
    "r0": "first zero of C(r) (length; NaN if C has no zero)",
    "nn_mean": "mean number of interacting neighbours per bird",
    "nn_hist": "neighbour-count distribution P(n), n = 0..max_neighbours (last bin: >=)",
    "speed_std": "standard deviation of individual speeds (length/time)",
    "corr_t": "times of the C(r) / speed-histogram samples",
    "corr_r": "bin centres of C(r) (length)",
    "corr_C": "C(r) of eq. (15) per sample (speed^2; NaN in empty bins)",
    "corr_n": "ordered pairs per C(r) bin per sample",
    "speed_edges": "bin edges of the single-bird speed histograms, in units of v0",
    "speed_hist": "histogram counts of |v_i|/v0 per sample",
    "pos": "final positions (N, 3)",
    "vel": "final velocities (N, 3)",
    "box": "box sides (L1, L2, L3)",
    "v0": "per-bird reference speeds (N,)",
}
_SERIES = ("t", "step", "s", "phi", "xi", "r0", "nn_mean", "nn_hist", "speed_std")
_CORR = ("corr_t", "corr_C", "corr_n", "speed_hist")


#: The embedded default run (``flockenv simulate`` with no config file). A marginal
#: flock of N = 4096 in the paper's weak-rewiring regime: the velocity dynamics is
#: invariant under v -> a v, v0 -> a v0, T -> a^2 T, while positions (hence the
#: rewiring of n_ij) move a times slower; v0 = 0.1, T = 5e-4 has the statistics of
#: v0 = 1, T = 0.05 (polarization 0.987) but keeps the neighbour count at 6.0-6.3
#: over 200 time units instead of letting it drift from 6 to 13 (README,
#: "Neighbour-count drift"). Mirrored by ``configs/sim/default.yaml``. It names no
#: ``run.output``: exactly this run writes :data:`DEFAULT_OUTPUT`, any variation of it
#: (``flockenv simulate L=5``) a file named after its config (:func:`default_output`).
DEFAULT_CONFIG: dict[str, dict[str, Any]] = {
    "sim": {"L": 16, "control": "marginal", "lam": 1.0, "v0": 0.1, "T": 5.0e-4, "dt": 0.01},
    "run": {"seed": 0, "steps": 20000, "thermalize": 2000},
}

#: Output of the embedded default run (``make demo``; the README names it).
DEFAULT_OUTPUT = "runs/default.npz"


@dataclass(frozen=True)
class RunConfig:
    """How long to run and what to record.

    Attributes:
        seed: seed of the run (initial state and noise).
        steps: production steps (recorded).
        thermalize: steps before recording starts (counted in the global step).
        sample_every: steps between time-series samples.
        corr_every: steps between stored ``C(r)`` curves and speed histograms
            (multiple of ``sample_every``).
        checkpoint_every: steps between checkpoints (multiple of ``sample_every``).
        dr: bin width of ``C(r)`` (length).
        min_pairs_per_bird: bins with fewer than ``ceil(min_pairs_per_bird * N)``
            ordered pairs are skipped by eq. (17) (see
            :func:`flockenv.observables.correlation_length`); relative to N so that
            small flocks keep their bins.
        corr_method: ``"auto"``, ``"exact"`` or ``"fast"`` (see observables.correlation).
        speed_bins: number of bins of the speed histograms on ``[0, speed_max] * v0``.
        speed_max: upper edge of the speed histograms in units of ``v0``.
        max_neighbours: last bin of the neighbour-count distribution.
        output: output ``.npz`` path. :func:`load_run_configs` replaces a missing one by
            :func:`default_output` (``runs/default.npz`` only for the embedded default
            run, ``runs/<config hash>.npz`` otherwise); the field's own default is
            ``runs/default.npz``.
    """

    seed: int = 0
    steps: int = 20000
    thermalize: int = 2000
    sample_every: int = 100
    corr_every: int = 1000
    checkpoint_every: int = 5000
    dr: float = 0.25
    min_pairs_per_bird: float = 0.1
    corr_method: str = "auto"
    speed_bins: int = 200
    speed_max: float = 2.5
    max_neighbours: int = 40
    output: str = DEFAULT_OUTPUT

    def __post_init__(self) -> None:
        def bad(name: str, msg: str) -> ConfigError:
            return ConfigError(f"run.{name}={getattr(self, name)!r}: {msg}")

        for name in (
            "seed",
            "steps",
            "thermalize",
            "sample_every",
            "corr_every",
            "checkpoint_every",
            "speed_bins",
            "max_neighbours",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise bad(name, "must be a non-negative integer")
        for name in ("sample_every", "corr_every", "checkpoint_every", "speed_bins"):
            if getattr(self, name) == 0:
                raise bad(name, "must be > 0")
        for name in ("corr_every", "checkpoint_every"):
            if getattr(self, name) % self.sample_every:
                raise bad(name, f"must be a multiple of sample_every={self.sample_every}")
        if self.steps % self.sample_every or self.thermalize % self.sample_every:
            raise bad(
                "steps",
                f"steps and thermalize must be multiples of sample_every={self.sample_every}",
            )
        if not (isinstance(self.dr, float | int) and self.dr > 0):
            raise bad("dr", "bin width must be > 0")
        if self.corr_method not in ("auto", "exact", "fast"):
            raise bad("corr_method", "must be auto, exact or fast")
        if not 0 <= self.min_pairs_per_bird < 1e3:
            raise bad("min_pairs_per_bird", "must be in [0, 1000)")
        if not self.speed_max > 0:
            raise bad("speed_max", "must be > 0")
        if not self.output or not str(self.output).endswith(".npz"):
            raise bad("output", "must be a path ending in .npz")


def load_run_configs(
    path: str | Path | None = None, overrides: Sequence[str] | Mapping[str, Any] = ()
) -> tuple[SimConfig, RunConfig]:
    """Read a run YAML (``sim:`` and ``run:`` sections) and apply overrides.

    Without ``run.output``, the output is :func:`default_output` of the configs:
    ``runs/default.npz`` for exactly the embedded default run, ``runs/<hash>.npz`` else.

    Args:
        path: YAML file, or ``None`` for the embedded default run :data:`DEFAULT_CONFIG`.
        overrides: ``key=value`` strings or a mapping (keys as described in the module doc).

    Returns:
        ``(sim_config, run_config)``, both validated.

    Raises:
        ConfigError: an invalid value, an unknown key or section, a section that is not
            a mapping, or malformed YAML.
        FileNotFoundError: ``path`` does not exist.
    """
    from flockenv.config import parse_overrides

    if path is None:
        data: dict[str, Any] = {k: dict(v) for k, v in DEFAULT_CONFIG.items()}
    else:
        data = load_yaml_mapping(path)
    where = path if path is not None else "default config"
    extra = sorted(set(data) - {"sim", "run"})
    if extra:
        raise ConfigError(f"{where}: unknown section(s) {extra}; expected 'sim' and 'run'")
    for section in ("sim", "run"):
        if data.get(section) is not None and not isinstance(data[section], Mapping):
            raise ConfigError(
                f"{where}: section {section!r} must be a mapping of key: value, "
                f"got {type(data[section]).__name__} {data[section]!r}"
            )
    sim = dict(data.get("sim") or {})
    run = dict(data.get("run") or {})
    sim_keys, run_keys = field_names(SimConfig), field_names(RunConfig)
    for key, value in parse_overrides(overrides).items():
        if key.startswith("sim."):
            sim[key[4:]] = value
        elif key.startswith("run."):
            run[key[4:]] = value
        elif key in sim_keys:
            sim[key] = value
        elif key in run_keys:
            run[key] = value
        else:
            raise ConfigError(
                f"override {key!r}: not a sim key {sorted(sim_keys)} "
                f"nor a run key {sorted(run_keys)}"
            )
    sim_cfg, run_cfg = SimConfig.from_dict(sim), dataclass_from_dict(RunConfig, run)
    if "output" not in run:
        run_cfg = replace(run_cfg, output=default_output(sim_cfg, run_cfg))
    return sim_cfg, run_cfg


@lru_cache(maxsize=1)
def _default_identity() -> str:
    d = DEFAULT_CONFIG
    return _identity(SimConfig.from_dict(dict(d["sim"])), dataclass_from_dict(RunConfig, d["run"]))


def default_output(sim_cfg: SimConfig, run_cfg: RunConfig) -> str:
    """The output path of a run that names none, derived from its configs.

    Returns:
        :data:`DEFAULT_OUTPUT` (``runs/default.npz``) if the configs are exactly those of
        the embedded default run :data:`DEFAULT_CONFIG`, else ``runs/<h>.npz`` with
        ``<h>`` the first 12 hex digits of the SHA-256 of the sim and run configs
        (``run.output`` excluded): one file per config, stable across sessions.
    """
    ident = _identity(sim_cfg, run_cfg)
    if ident == _default_identity():
        return DEFAULT_OUTPUT
    return f"runs/{hashlib.sha256(ident.encode()).hexdigest()[:12]}.npz"


def checkpoint_path(output: str | Path) -> Path:
    """Where the checkpoint of an output file lives (``<output>.ckpt.npz``)."""
    p = Path(output)
    return p.with_name(p.name[: -len(".npz")] + ".ckpt.npz")


def _identity(sim_cfg: SimConfig, run_cfg: RunConfig) -> str:
    # What must match for a checkpoint to be resumed (output path excluded, so a
    # moved run still resumes).
    run = asdict(run_cfg)
    run.pop("output")
    return json.dumps({"sim": sim_cfg.identity_dict(), "run": run}, sort_keys=True)


class _Recorder:
    """Accumulates the time series and correlation samples of one run."""

    def __init__(self, sim: Simulation, run: RunConfig) -> None:
        self.run = run
        self.sim = sim
        self.series: dict[str, list] = {k: [] for k in _SERIES}
        self.samples: dict[str, list] = {k: [] for k in _CORR}
        # Bins with fewer than min_pairs pairs are ignored by eq. (17): a sparse
        # first bin fluctuating below zero would otherwise end the integral at r ~ 0.
        min_pairs = max(1, math.ceil(run.min_pairs_per_bird * sim.N))
        self.corr = SpeedCorrelation(dr=run.dr, method=run.corr_method, min_pairs=min_pairs)
        # Bin centres depend only on the box and dr; computing them once up front
        # keeps checkpoints written before the first C(r) sample well-formed.
        self.corr_r = self.corr.compute(sim.pos, sim.vel, sim.box).r
        self.edges = np.linspace(0.0, run.speed_max, run.speed_bins + 1)

    def sample(self, t: float, with_corr: bool) -> None:
        sim, run = self.sim, self.run
        vel = np.asarray(sim.vel)
        speeds = np.linalg.norm(vel, axis=1)
        sc = self.corr.compute(sim.pos, vel, sim.box)
        xi, r0 = sc.xi, sc.r0
        counts = sim.neighbour_counts
        self.series["t"].append(t)
        self.series["step"].append(sim.step_count)
        self.series["s"].append(speeds.mean())
        self.series["phi"].append(polarization(vel))
        self.series["xi"].append(xi)
        self.series["r0"].append(r0)
        self.series["nn_mean"].append(counts.mean())
        self.series["nn_hist"].append(neighbour_count_distribution(counts, run.max_neighbours))
        self.series["speed_std"].append(speeds.std())
        if with_corr:
            self.samples["corr_t"].append(t)
            self.samples["corr_C"].append(sc.C)
            self.samples["corr_n"].append(sc.n_pairs)
            hist, _ = np.histogram(speeds / sim.v0, bins=self.edges)
            self.samples["speed_hist"].append(hist)

    def arrays(self) -> dict[str, np.ndarray]:
        run = self.run
        out: dict[str, np.ndarray] = {}
        for k, v in self.series.items():
            if k == "nn_hist":
                out[k] = np.array(v, dtype=np.float64).reshape(len(v), run.max_neighbours + 1)
            elif k == "step":
                out[k] = np.array(v, dtype=np.int64)
            else:
                out[k] = np.array(v, dtype=np.float64)
        nb = len(self.corr_r)
        out["corr_t"] = np.array(self.samples["corr_t"], dtype=np.float64)
        out["corr_C"] = np.array(self.samples["corr_C"], dtype=np.float64).reshape(-1, nb)
        out["corr_n"] = np.array(self.samples["corr_n"], dtype=np.int64).reshape(-1, nb)
        out["corr_r"] = self.corr_r
        out["speed_hist"] = np.array(self.samples["speed_hist"], dtype=np.int64).reshape(
            -1, run.speed_bins
        )
        out["speed_edges"] = self.edges
        return out

    def load(self, data: Mapping[str, np.ndarray]) -> None:
        for k in _SERIES:
            self.series[k] = list(data[k])
        for k in _CORR:
            self.samples[k] = list(data[k])


class _StopFlag:
    """Turns SIGINT/SIGTERM into a flag checked at sample boundaries (graceful checkpoint)."""

    def __init__(self) -> None:
        self.hit = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _StopFlag:
        try:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        except ValueError:  # not in the main thread: keep default handlers
            self._old.clear()
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        self.hit = True

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


_OUTPUT_WHAT = "run.output (the simulation result)"


class RunInterrupted(RuntimeError):
    """The run was stopped by a signal after writing a checkpoint; rerun to resume."""


def simulate(
    sim_cfg: SimConfig,
    run_cfg: RunConfig,
    *,
    progress: bool = True,
    resume: bool = True,
    overwrite: bool = False,
) -> Path:
    """Run (or resume, or skip if finished) one simulation and write its output file.

    Args:
        sim_cfg: physics parameters.
        run_cfg: run length, sampling and output path.
        progress: show a tqdm progress bar (only when stderr is a terminal, or with
            ``FLOCKENV_PROGRESS=1``: :func:`flockenv.io.progress_enabled`).
        resume: continue from ``<output>.ckpt.npz`` if it exists (its configs must match).
        overwrite: recompute even if the output exists (and ignore checkpoints).

    Returns:
        Path of the output file.

    Raises:
        ConfigError: a checkpoint or output exists for different parameters; or,
            before any step, the output cannot be written (a folder at its path, a
            file where a folder is needed, an unwritable folder) or ``init_file`` is
            missing.
        RunInterrupted: SIGINT/SIGTERM arrived; a checkpoint was written first.
    """
    out = Path(run_cfg.output)
    ckpt = checkpoint_path(out)
    ident = _identity(sim_cfg, run_cfg)
    code = code_key("simulate")
    if out.is_dir():  # not an output to skip: the message of check_writable_file
        check_writable_file(out, _OUTPUT_WHAT)
    if out.exists() and not overwrite:
        meta = read_meta(out)
        if meta.get("identity") != ident:
            raise ConfigError(
                f"output={out} exists from a run with other parameters; choose another "
                "run.output or pass overwrite (--overwrite)"
            )
        if meta.get("code") == code:
            return out
        # Same parameters, other code (another engine version, or a file from before
        # outputs recorded their code): never served; recomputed and replaced.
        print(
            f"flockenv simulate: {out} was computed by other code "
            f"({meta.get('code', 'unrecorded')}, now {code}); recomputing it",
            file=sys.stderr,
        )
    # Found now, not after hours of computing (the checkpoints go beside the output).
    check_writable_file(out, _OUTPUT_WHAT)
    total = run_cfg.thermalize + run_cfg.steps
    sim: Simulation
    rec: _Recorder
    resumed = False
    if resume and not overwrite and ckpt.exists():
        with np.load(ckpt) as data:
            meta = json.loads(str(data["meta"]))
            if meta.get("identity") != ident:
                raise ConfigError(
                    f"checkpoint {ckpt} belongs to a run with other parameters; delete it or "
                    "pass --restart / --overwrite"
                )
            if meta.get("code") == code:
                sim = Simulation(sim_cfg, state=SimState.from_arrays(data, prefix="state_"))
                rec = _Recorder(sim, run_cfg)
                rec.load(data)
                resumed = True
            else:
                # Continuing it would join two codes' trajectories in one result.
                print(
                    f"flockenv simulate: checkpoint {ckpt} was written by other code "
                    f"({meta.get('code', 'unrecorded')}, now {code}); starting the run afresh",
                    file=sys.stderr,
                )
    if not resumed:
        if sim_cfg.init == "snapshot" and sim_cfg.init_file:
            check_readable_file(sim_cfg.init_file, "sim.init_file (the initial snapshot)")
        sim = Simulation(sim_cfg, seed=run_cfg.seed)
        rec = _Recorder(sim, run_cfg)
    base_meta = {
        "format": FORMAT,
        "sim": sim_cfg.to_dict(),
        "run": asdict(run_cfg),
        "identity": ident,
        "code": code,
        "version": code_version(),
    }

    def write_checkpoint() -> None:
        arrays = rec.arrays()
        arrays.update(sim.get_state().to_arrays(prefix="state_"))
        arrays["meta"] = np.array(json.dumps({**base_meta, "kind": "checkpoint"}))
        savez_atomic(ckpt, arrays)

    from tqdm.auto import tqdm

    bar = tqdm(
        total=total,
        initial=sim.step_count,
        disable=not progress_enabled(progress),
        unit="step",
        desc=out.stem,
        dynamic_ncols=True,
    )
    started = time.time()
    with _StopFlag() as stop, bar:
        while sim.step_count < total:
            sim.step(run_cfg.sample_every)
            bar.update(run_cfg.sample_every)
            prod = sim.step_count - run_cfg.thermalize
            if prod > 0:
                rec.sample(prod * sim_cfg.dt, with_corr=prod % run_cfg.corr_every == 0)
                bar.set_postfix(s=f"{rec.series['s'][-1]:.3f}", xi=f"{rec.series['xi'][-1]:.2f}")
            if sim.step_count < total and (
                sim.step_count % run_cfg.checkpoint_every == 0 or stop.hit
            ):
                write_checkpoint()
            if stop.hit and sim.step_count < total:
                raise RunInterrupted(
                    f"interrupted at step {sim.step_count}/{total}; checkpoint {ckpt} written, "
                    "rerun the same command to resume"
                )
    arrays = rec.arrays()
    state = sim.get_state()
    arrays.update(pos=state.pos, vel=state.vel, box=sim.box, v0=state.v0)
    meta = {
        **base_meta,
        "kind": "result",
        "N": sim.N,
        "steps_total": total,
        "wall_seconds_last_segment": round(time.time() - started, 3),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "arrays": {k: ARRAY_DOCS[k] for k in arrays},
    }
    arrays["meta"] = np.array(json.dumps(meta))
    savez_atomic(out, arrays)
    ckpt.unlink(missing_ok=True)
    # A kill -9 during a checkpoint (or result) write leaves its temporary file behind;
    # the run is done, so nothing writes either path any more.
    remove_stale_temps(ckpt)
    remove_stale_temps(out)
    return out


def read_meta(path: str | Path) -> dict[str, Any]:
    """The ``meta`` JSON of an output or checkpoint file."""
    with np.load(path) as data:
        return json.loads(str(data["meta"]))


def load_result(path: str | Path) -> dict[str, Any]:
    """Load an output file: all arrays plus ``meta`` (a dict)."""
    with np.load(path) as data:
        out: dict[str, Any] = {k: np.array(data[k]) for k in data.files if k != "meta"}
        out["meta"] = json.loads(str(data["meta"]))
    return out


def summarize(result: Mapping[str, Any]) -> dict[str, float]:
    """Time averages of the main series of a loaded result (for printing)."""

    def mean(k: str) -> float:
        v = np.asarray(result[k], dtype=np.float64)
        v = v[np.isfinite(v)]
        return float(v.mean()) if v.size else math.nan

    return {
        "N": float(result["meta"]["N"]),
        "s_mean": mean("s"),
        "s_std": float(np.std(result["s"])) if len(result["s"]) else math.nan,
        "phi_mean": mean("phi"),
        "xi_mean": mean("xi"),
        "r0_mean": mean("r0"),
        "nn_mean": mean("nn_mean"),
    }
