r"""Train one shared PPO speed controller across flock sizes (``flockenv train CONFIG``).

:func:`train` is the training; the command line is :func:`agents.train.main`.

Every bird of every training flock is one slot of a
:class:`flockenv.wrappers.sb3.FlockVecEnv` (parameter sharing: one policy for all
birds of all sizes). The policy maps a bird's observation (the env's index table:
``speed, ref_speed`` and the configured ``features``) to its speed force; the
reward is the env's team reward (``w_corr xi / L - w_drift ((s - v0)/v0)^2``, the
default weights unless ``env:`` overrides them), identical for every bird of a
flock. Flocks of several sizes are trained together because the linear/marginal
difference only shows across sizes (eq. 7: a weak linear law lets small flocks'
group speed drift; a stiff one caps ``xi``, eq. 5).

Config (YAML, rl-zoo style; every key below, unknown keys raise
:class:`~flockenv.config.ConfigError`; ``key=value`` overrides, dotted into sections)::

    seed: 0                  # PPO, torch, the vec env and every episode seed
    total_timesteps: 2.0e7   # agent-steps (one bird, one env step)
    sizes: [4, 6, 8]         # training flocks: cubes L (N = L^3) or boxes [L1, L2, L3]
    env: {...}               # flock_v0 arguments shared by all flocks (configs/env)
    ppo: {...}               # stable_baselines3.PPO arguments (n_steps, batch_size, ...,
                             # policy_kwargs: {net_arch: [64, 64], log_std_init: -3});
                             # values checked by validate_ppo (PPO_VALUE_SPECS)
    action_scale: 1.0        # force = action_scale * action (agents see O(1) actions)
    actor_features: null     # optional: the features the actor sees (the critic sees all;
                             # agents.ctde.MaskedActorPolicy), e.g. all but the global ones
    critic_features: null    # optional: the columns the critic sees (default all), e.g.
                             # only the global [mean_speed, polarization]
    obs_norm: none           # "snapshots": both networks see (obs - center) / scale, fixed
                             # per-column constants from the training flocks' warm-start
                             # states (saved in the policy and in run.json)
    torch_threads: 1         # 2 threads collapse PPO throughput on this 2-core machine
    numba_threads: 1         # physics threads: flocks of N <= 512 gain nothing from 2, and
                             # 2 threads on a core shared with another job stall (measured:
                             # 1.5 k instead of 20 k agent-steps/s)
    checkpoint_every: 2.0e6  # agent-steps between checkpoints
    output: runs/train/default
    init_policy: null        # a trained run (folder or model.zip) to start from: its policy
                             # weights (and obs_norm constants) replace the fresh ones; the
                             # networks and observation columns must match
    exploration: bird        # "flock": gSDE (ppo.use_sde: true) with one exploration
                             # matrix per flock, shared by its birds (agents.ctde)

Outputs in ``output/``:

* ``model.zip`` -- the final model (SB3 format, ``PPO.load``);
* ``run.json`` -- the full resolved config, the env arguments the policy needs
  (``env``: features, a_max, substeps, ...; read by :func:`agents.policies.load_ppo`),
  the training sizes, the code version, timesteps done and wall time;
* ``checkpoints/ckpt_<timesteps>.zip`` -- periodic checkpoints;
* ``episodes.csv`` -- one row per finished training episode (flock size, per-bird
  return, ``s/v0``, ``Phi``, ``xi/L``, drift penalty);
* ``tb/`` -- TensorBoard (``tensorboard --logdir OUTPUT/tb``): one SB3 logger per
  process, so all checkpoint chunks of a run write one events file; a resumed run
  adds a second file to the same folder (TensorBoard shows the folder as one run);
  starting over deletes the folder. Every scalar is written at the agent-step of the
  rollout it describes:

  - ``train/loss``, ``train/policy_gradient_loss``, ``train/value_loss``,
    ``train/entropy_loss``, ``train/approx_kl``, ``train/clip_fraction``,
    ``train/clip_range``, ``train/explained_variance``, ``train/learning_rate``,
    ``train/std`` (exploration std) -- the PPO update made on that rollout, every
    rollout including the last of each chunk (``train/clip_range_vf`` too when
    ``ppo.clip_range_vf`` is set);
  - ``time/fps`` (agent-steps per second since the chunk started);
  - ``rollout/ep_rew_mean``, ``rollout/ep_len_mean`` (SB3's ``VecMonitor``: per-bird
    return and length over the last ``stats_window_size`` finished bird-episodes),
    once an episode has ended;
  - per flock size ``N``, over the episodes of that size that ended in the rollout:
    ``size_N/return``, ``size_N/corr_term``, ``size_N/drift_penalty``,
    ``size_N/s_over_v0``, ``size_N/polarization``, ``size_N/xi_over_L``.

**Resume.** Rerunning the same command continues from the newest checkpoint
(``--restart`` starts over; a changed config raises, naming the differing key).
The flocks restart fresh episodes at the resume point, so a resumed run is not
bitwise the uninterrupted one, but no finished work is lost: at most
``checkpoint_every`` agent-steps are redone. A run that has reached
``total_timesteps`` returns at once; a folder without a checkpoint (or a run stopped
before its first one) starts over whatever its ``run.json`` says.

**Interruption.** Ctrl-C or SIGTERM stops training at the next env step: the model as
of its last PPO update is saved as a checkpoint (``checkpoints/ckpt_<timesteps>.zip``;
the steps of the unfinished rollout are not counted) and ``run.json`` is updated; one
line says ``interrupted at N agent-steps; checkpoint ... written; rerun the same
command to resume`` and the exit status is 130 (:class:`TrainInterrupted`). A second
Ctrl-C stops at once, without a checkpoint.

**Validation.** The config (:mod:`agents.train.config`, re-exported here), every
``ppo:`` value included, is checked when it is loaded (:class:`TrainConfig`), before
anything is written or trained: a bad value raises
:class:`~flockenv.config.ConfigError` naming the key and the expected type
(``ppo.n_steps='abc': must be an integer > 0``). Numbers written as strings
(``"3e-4"``) are converted, and ``run.json`` records the converted values.

**Reproducibility.** Same config and seed give the same model (PPO and torch
seeded, torch on one thread, the env's noise counter-based): tested.

**Action scale.** The force is ``action_scale`` times the policy's action
(:class:`~flockenv.wrappers.sb3.ScaledActions`), clipped to ``[-a_max, a_max]``.
The paper's laws need forces of order ``1e-3``--``1e-1`` at ``|v - v0| = 0.2 v0``,
while an untrained SB3 policy outputs ``~0.01`` with unit exploration std; a
constant force bias of ``0.01`` moves the group speed by ``0.5 v0`` in one
50-time-unit episode (measured: untrained policies in raw force units sent
``s / v0`` to 0.7 or 1.7 within a few episodes). The default config uses
``action_scale = 0.02`` (action 1 = force 0.02), ``a_max = 0.5`` and
``exp(log_std_init) = 0.5`` (force std 0.01: velocity kicks of ``1e-3`` per env
step, far below the thermal ``sqrt(2 T 0.1) = 0.045``). :func:`agents.policies.load_ppo`
applies the scale saved in ``run.json``.

**Observation standardisation** (``obs_norm: snapshots``). The policy's inputs are
raw by default: the speed column sits at ~1 with a spread of ~0.1, the neighbour
count at ~7. ``snapshots`` makes both networks see ``(obs - center) / scale`` with
constants fixed before training (:func:`observation_standardisation`: median and
robust spread of the reset observations of every training flock for 8 seeds), stored
as buffers of :class:`agents.ctde.MaskedActorPolicy`, so the saved model maps raw
observations to actions by itself and every loader (analysis, frontier) works
unchanged. Fixed constants rather than SB3's running ``VecNormalize``: the policy
stays one file and one function of the observation.
"""

from __future__ import annotations

import contextlib
import csv
import json
import shutil
import signal
import sys
import time
from pathlib import Path
from typing import Any

from agents.train.config import (  # noqa: F401 - re-exported: the config lives there
    DEFAULT_CONFIG,
    DEFAULT_CONFIG_NAME,
    POLICY_KWARGS_SPECS,
    PPO_DEFAULTS,
    PPO_RESERVED,
    PPO_VALUE_SPECS,
    ROOT,
    STANDARDISATION_SEEDS,
    TrainConfig,
    check_value,
    load_config,
    observation_standardisation,
    validate_ppo,
)
from flockenv.config import ConfigError
from flockenv.io import progress_enabled, write_atomic
from flockenv.rollout import summarize_by

#: Episode means logged per flock size (``size_N/<key>``).
SIZE_SCALARS = ("return", "corr_term", "drift_penalty", "s_over_v0", "polarization", "xi_over_L")
EPISODE_FIELDS = (
    "timesteps",
    "flock",
    "N",
    "L",
    "return",
    "length",
    "s_over_v0",
    "polarization",
    "xi_over_L",
    "drift_penalty",
    "corr_term",
    "terminated",
)


#: Exit status of a training run stopped by SIGINT or SIGTERM (as ``flockenv simulate``).
EXIT_INTERRUPTED = 130


class TrainInterrupted(RuntimeError):
    """Training was stopped by SIGINT/SIGTERM after writing a checkpoint; rerun to resume.

    Attributes:
        timesteps: agent-steps the checkpoint holds.
        checkpoint: the checkpoint written.
    """

    def __init__(self, timesteps: int, checkpoint: Path) -> None:
        self.timesteps = int(timesteps)
        self.checkpoint = Path(checkpoint)
        super().__init__(
            f"interrupted at {self.timesteps} agent-steps; checkpoint {self.checkpoint} "
            "written; rerun the same command to resume"
        )


class StopFlag:
    """SIGINT/SIGTERM -> a flag that the training callback checks at every env step.

    Used as a context manager around the learn loop (the handlers are restored on exit;
    outside the main thread, where signals cannot be caught, it only holds the flag). The
    first signal sets :attr:`hit`; a second one raises ``KeyboardInterrupt`` (stop now,
    no checkpoint).
    """

    def __init__(self) -> None:
        self.hit = False
        self._old: dict[int, Any] = {}

    def __enter__(self) -> StopFlag:
        try:
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, self._handle)
        except ValueError:  # not in the main thread: keep the default handlers
            self._old.clear()
        return self

    def _handle(self, signum: int, frame: Any) -> None:
        if self.hit:
            raise KeyboardInterrupt
        self.hit = True
        print(
            f"flockenv train: {signal.Signals(signum).name}: stopping at the next env step to "
            "write a checkpoint (again to stop at once, without one)",
            file=sys.stderr,
        )

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old.clear()


# ------------------------------------------------------------------- callbacks
def _make_callback(vec: Any, out: Path, total: int, progress: bool, stop: StopFlag | None = None):
    from stable_baselines3.common.callbacks import BaseCallback

    class FlockLogger(BaseCallback):
        """Per-size episode physics to tensorboard and episodes.csv; progress; the stop flag.

        When ``stop`` is hit, :meth:`_on_step` ends ``learn()`` (SB3 stops when a callback
        returns ``False``) and sets the model's step count back to the start of the
        unfinished rollout, which is discarded: the count is then what the policy was
        trained on, and the checkpoint the trainer writes next resumes from there.
        """

        def __init__(self) -> None:
            super().__init__()
            self.bar = None
            self.rollout_start = 0

        def _on_training_start(self) -> None:
            if progress_enabled(progress):
                from tqdm import tqdm

                self.bar = tqdm(
                    total=total,
                    initial=self.model.num_timesteps,
                    unit="agent-step",
                    unit_scale=True,
                    desc="PPO",
                    file=sys.stderr,
                )
            new = not (out / "episodes.csv").exists()
            self.csv_file = open(out / "episodes.csv", "a", newline="")  # noqa: SIM115
            self.writer = csv.DictWriter(self.csv_file, fieldnames=EPISODE_FIELDS)
            if new:
                self.writer.writeheader()

        def _flush_update(self) -> None:
            # SB3 records train/* after its dump of an iteration and writes them with the
            # next one; write them now, at the step of the rollout they were trained on,
            # so the last update of every learn() chunk is not lost.
            if self.logger.name_to_value:
                self.logger.dump(self.model.num_timesteps)

        def _on_rollout_start(self) -> None:
            self._flush_update()
            self.rollout_start = self.model.num_timesteps

        def _on_step(self) -> bool:
            if stop is not None and stop.hit:
                self.model.num_timesteps = self.rollout_start
                return False
            if self.bar is not None:
                self.bar.update(self.model.num_timesteps - self.bar.n)
            return True

        def _on_rollout_end(self) -> None:
            finished = vec.pop_finished_episodes()
            for ep in finished:
                row = {k: ep.get(k) for k in EPISODE_FIELDS if k != "timesteps"}
                self.writer.writerow({"timesteps": self.model.num_timesteps, **row})
            self.csv_file.flush()
            # Every key is in every record (flockenv.rollout.EpisodeMeans).
            for row in summarize_by(finished, "N", SIZE_SCALARS):
                for key in SIZE_SCALARS:
                    self.logger.record(f"size_{row['N']}/{key}", row[key])

        def _on_training_end(self) -> None:
            self._flush_update()
            if self.bar is not None:
                self.bar.close()
            self.csv_file.close()

    return FlockLogger()


# ------------------------------------------------------------------------ run
def _checkpoints(out: Path) -> list[tuple[int, Path]]:
    found = []
    for p in (out / "checkpoints").glob("ckpt_*.zip"):
        try:
            found.append((int(p.stem.split("_")[1]), p))
        except (IndexError, ValueError):
            continue
    return sorted(found)


def _diff_keys(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff_keys(a.get(k), b.get(k), f"{prefix}{k}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def _clear_run(out: Path) -> None:
    """Delete a run's outputs (checkpoints, episodes, model, tensorboard events, run.json)."""
    for _, p in _checkpoints(out):
        p.unlink()
    for name in ("episodes.csv", "model.zip", "run.json"):
        (out / name).unlink(missing_ok=True)
    shutil.rmtree(out / "tb", ignore_errors=True)


def policy_env_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """The env arguments shared by the training flocks (all but the geometry)."""
    env = cfg.env_configs()[0].to_dict()
    for key in ("L", "box"):
        env.pop(key, None)
    return json.loads(json.dumps(env))


def load_policy_weights(model: Any, source: str | Path) -> None:
    """Copy a trained run's policy parameters (and buffers) into ``model``'s policy.

    A source trained without gSDE may start a gSDE run (``exploration: flock``): its
    networks are copied and the exploration parameters (``log_std``, of another shape
    under gSDE) keep their fresh initialisation.

    Args:
        model: a freshly built PPO model.
        source: a training run folder (its ``model.zip``) or a ``model.zip``.

    Raises:
        ConfigError: no such model, or its policy does not fit ``model``'s (other
            network sizes, observation columns or policy class), naming ``init_policy``.
    """
    from stable_baselines3 import PPO

    from agents.policies import _ppo_paths

    try:
        path = _ppo_paths(Path(source))[0]  # the analysis tools' rule for a run folder
    except ValueError:
        path = None
    if path is None or not path.is_file():
        raise ConfigError(
            f"init_policy={str(source)!r}: no model.zip there; give a finished training run "
            "folder or its model.zip"
        )
    src = PPO.load(path, device="cpu").policy
    dst = model.policy
    if type(src) is not type(dst) or src.observation_space != dst.observation_space:
        raise ConfigError(
            f"init_policy={str(source)!r}: its policy ({type(src).__name__}, observations "
            f"{src.observation_space}) does not fit this run's ({type(dst).__name__}, "
            f"{dst.observation_space}); use the same features, actor/critic columns and obs_norm"
        )
    theirs, ours = src.state_dict(), dst.state_dict()
    # A policy trained without gSDE brings its networks to a gSDE run; the exploration
    # parameters (log_std: one per action without gSDE, a latent x action matrix with
    # it) start fresh from ppo.policy_kwargs.log_std_init.
    fresh = {"log_std"} if dst.use_sde and not src.use_sde else set()
    if theirs.keys() != ours.keys() or any(
        theirs[k].shape != ours[k].shape for k in ours if k not in fresh
    ):
        raise ConfigError(
            f"init_policy={str(source)!r}: its networks differ from this run's "
            "(ppo.policy_kwargs net_arch, masks or obs_norm); use the same policy settings"
        )
    dst.load_state_dict({k: ours[k] if k in fresh else v for k, v in theirs.items()})


def train(
    cfg: TrainConfig, progress: bool = True, resume: bool = True, handle_signals: bool = True
) -> Path:
    """Train (or resume) and return the path of ``model.zip`` (``flockenv train`` minus the CLI).

    Args:
        cfg: the training run (its ``output`` is the run folder).
        progress: a progress bar on stderr.
        resume: continue from the newest checkpoint (``False``: start over, deleting the
            old checkpoints, ``episodes.csv`` and ``model.zip``).
        handle_signals: during training, SIGINT/SIGTERM stop at the next env step and
            write a checkpoint (:class:`StopFlag`; only in the main thread), then raise
            :class:`TrainInterrupted`. ``False``: the default handlers
            (``KeyboardInterrupt``, no checkpoint).

    Raises:
        ConfigError: ``cfg.output`` holds a run with a different config.
        TrainInterrupted: SIGINT/SIGTERM arrived; a checkpoint was written first.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import VecMonitor

    from flockenv.parallel import set_numba_threads
    from flockenv.provenance import code_version
    from flockenv.wrappers.sb3 import FlockVecEnv, ScaledActions

    torch.set_num_threads(int(cfg.torch_threads))
    # numba.set_num_threads, never the NUMBA_NUM_THREADS variable (README pitfall).
    set_numba_threads(cfg.numba_threads)
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    total = int(cfg.total_timesteps)
    run_json = out / "run.json"
    # cfg is validated (TrainConfig: every ppo value typed); run.json records these values.
    meta_cfg = cfg.to_dict()
    ckpts = _checkpoints(out) if resume else []
    finished = (out / "model.zip").exists()
    wall0 = 0.0
    if resume and run_json.exists() and (ckpts or finished):
        old = json.loads(run_json.read_text())
        diff = [k for k in _diff_keys(old.get("config", {}), meta_cfg) if k not in ("output",)]
        diff = [k for k in diff if k != "total_timesteps"]
        if diff:
            raise ConfigError(
                f"{out}: holds a run with a different config (keys {diff}); use another "
                "output, or --restart to start over"
            )
        if old.get("timesteps_done", 0) >= total and finished:
            return out / "model.zip"
        if ckpts:
            wall0 = float(old.get("wall_time", 0.0))
    if not ckpts:
        # Nothing to continue from (a new folder, --restart, or a run stopped before
        # its first checkpoint): start over, so no stale output (or a stale run.json
        # whose config differs) survives.
        _clear_run(out)

    vec = FlockVecEnv(cfg.env_configs(), seed=int(cfg.seed))
    env = VecMonitor(ScaledActions(vec, cfg.action_scale) if cfg.action_scale != 1 else vec)
    t0 = time.perf_counter()
    if ckpts:
        steps0, path = ckpts[-1]
        model = PPO.load(path, env=env, device="cpu")
        model.set_random_seed(int(cfg.seed) + steps0)
        print(f"resuming from {path} ({steps0} agent-steps)", file=sys.stderr)
    else:
        kwargs = cfg.ppo_kwargs
        policy: Any = "MlpPolicy"
        masked = cfg.actor_features is not None or cfg.critic_features is not None
        if masked or cfg.obs_norm != "none" or cfg.exploration == "flock":
            from agents.ctde import MaskedActorPolicy, actor_mask, column_mask

            policy = MaskedActorPolicy
            feats = cfg.env_configs()[0].features
            masks: dict[str, Any] = {"actor_mask": actor_mask(feats, cfg.actor_features)}
            if cfg.critic_features is not None:
                masks["critic_mask"] = column_mask(feats, cfg.critic_features, "critic_features")
            if cfg.obs_norm == "snapshots":
                masks["obs_center"], masks["obs_scale"] = observation_standardisation(cfg)
            kwargs["policy_kwargs"] = {**kwargs["policy_kwargs"], **masks}
        model = PPO(
            policy,
            env,
            seed=int(cfg.seed),
            device="cpu",
            verbose=0,
            **kwargs,
        )
        if cfg.init_policy is not None:
            load_policy_weights(model, cfg.init_policy)
    if cfg.exploration == "flock":
        model.policy.noise_groups = torch.tensor(vec.slot_flocks, dtype=torch.int64)
    # One logger for the whole run: every learn() chunk writes to the same events file
    # (SB3 would otherwise configure a new logger, hence a new file, per learn call).
    model.set_logger(configure(str(out / "tb"), ["tensorboard"]))
    version = code_version()

    def write_meta(done: int) -> None:
        meta = {
            "config": meta_cfg,
            "env": policy_env_kwargs(cfg),
            "sizes": meta_cfg["sizes"],
            "flock_sizes": list(vec.flock_sizes),
            "code_version": version,
            "timesteps_done": int(done),
            "wall_time": wall0 + time.perf_counter() - t0,
            "ppo": json.loads(json.dumps(cfg.ppo_kwargs)),
            "actor_features": meta_cfg.get("actor_features"),
            "critic_features": meta_cfg.get("critic_features"),
            "action_scale": float(cfg.action_scale),
        }
        pk = getattr(model.policy, "obs_center", None)
        if pk is not None:
            meta["obs_center"] = pk
            meta["obs_scale"] = model.policy.obs_scale
        write_atomic(run_json, json.dumps(meta, indent=2) + "\n")

    write_meta(model.num_timesteps)
    stop = StopFlag() if handle_signals else None
    callback = _make_callback(vec, out, total, progress, stop)
    every = int(cfg.checkpoint_every)
    (out / "checkpoints").mkdir(exist_ok=True)
    try:
        with stop if stop is not None else contextlib.nullcontext():
            while model.num_timesteps < total:
                # Learn in chunks that end on a checkpoint; PPO rounds each chunk up to
                # whole rollouts (n_steps * num_envs agent-steps).
                target = min(total, (model.num_timesteps // every + 1) * every)
                model.learn(
                    total_timesteps=target - model.num_timesteps,
                    callback=callback,
                    reset_num_timesteps=False,
                    tb_log_name="ppo",
                )
                # The periodic checkpoint, or (stopped by a signal) the one to resume from.
                ckpt = out / "checkpoints" / f"ckpt_{model.num_timesteps}.zip"
                model.save(ckpt)
                write_meta(model.num_timesteps)
                if stop is not None and stop.hit and model.num_timesteps < total:
                    raise TrainInterrupted(model.num_timesteps, ckpt)
    finally:
        model.logger.dump(model.num_timesteps)  # anything still pending (normally nothing)
        model.logger.close()
        env.close()
    model.save(out / "model.zip")
    write_meta(model.num_timesteps)
    return out / "model.zip"


def report(model_path: Path) -> str:
    """One line on a finished run (what ``flockenv train`` prints), read from ``run.json``."""
    meta = json.loads((Path(model_path).parent / "run.json").read_text())
    return (
        f"wrote {model_path} ({meta['timesteps_done']} agent-steps, "
        f"{meta['wall_time']:.0f} s; sizes N = {meta['flock_sizes']})"
    )
