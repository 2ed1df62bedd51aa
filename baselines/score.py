r"""Score any policy on a task's protocol from Python, beside the baselines: :func:`score`.

``flockenv evaluate CONFIG --policy SPEC`` from a script or a notebook: the policy (a
function ``obs (N, k) -> forces (N, 1)``, a factory ``make(env)`` returning one, a
``module:callable``, a PPO run folder or a law file; :mod:`baselines.policy_spec`) runs
on the task's sizes and seeds beside its baseline controllers, under the same protocol
(:mod:`baselines.evaluate.run`): it starts from the reference controller's warm-start snapshot,
burns in under itself, then runs the measured episode. The result is the leaderboard:
reward ± seed noise over sizes, per size, and the difference from the reference on the
same seeds with its seed noise paired by seed,

.. math::

    \Delta = \bar r_\mathrm{policy} - \bar r_\mathrm{ref}, \qquad
    \sigma_\Delta = \frac{1}{n_\mathrm{sizes}} \sqrt{\sum_z \frac{\mathrm{Var}(d_z)}{n_z}},

with ``d_z`` the per-seed reward differences at size ``z`` (``n_z`` seeds) and rewards per
env step (dimensionless: ``xi / xi_ref - 2.5 |s_avg / v0 - 1|`` on ``flock_v1``/``v2``).

Cost: the policy is called once per decision. The full ``flock_v2`` protocol is 20000
decisions per ``3^3`` episode plus a 200-time-unit burn-in (2000 decisions), and 2002
decisions of 1024 birds per ``64 x 4 x 4`` one; ``seeds`` and ``sizes`` (or
``overrides`` such as ``episode.max_steps=...``) make a quick look cheaper.
"""

from __future__ import annotations

import pickle
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from baselines.controllers import controller_label
from baselines.evaluate.config import EvalConfig
from baselines.evaluate.report import (
    aggregate,
    leaderboard,
    leaderboard_markdown,
    summarize,
    write_reports,
)
from baselines.evaluate.run import run_all
from baselines.policy_spec import PolicyError, PolicySpec
from flockenv.config import ConfigError, apply_overrides, load_yaml_mapping, resolve_config

_CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "eval"
#: The evaluation config of each task (sizes, seeds, baselines, reference, protocol).
TASK_EVAL_CONFIGS: dict[str, Path] = {
    "flock_v0": _CONFIGS / "baselines.yaml",
    "flock_v1": _CONFIGS / "flock_v1.yaml",
    "flock_v2": _CONFIGS / "flock_v2.yaml",
}


@dataclass
class Leaderboard:
    """The result of :func:`score`.

    Attributes:
        rows: one entry per controller and policy, best first
            (:func:`baselines.evaluate.report.leaderboard`: ``rank, label, kind, reward,
            reward_se, sizes, diff, se_paired, pairs, burn_in_time, is_reference``).
        records: the run records (one per controller or policy, size and seed).
        config: the evaluation that ran.
        wall: its wall time (s).
    """

    rows: list[dict[str, Any]]
    records: list[dict[str, Any]]
    config: EvalConfig
    wall: float

    def row(self, label: str) -> dict[str, Any]:
        """The entry of ``label``.

        Raises:
            KeyError: no such controller or policy (the message lists them).
        """
        for r in self.rows:
            if r["label"] == label:
                return r
        raise KeyError(
            f"{label!r}: not on the leaderboard; labels {[r['label'] for r in self.rows]}"
        )

    def markdown(self) -> str:
        """The leaderboard as a markdown table."""
        sizes = [z.label for z in self.config.sizes]
        return "\n".join(leaderboard_markdown(self.rows, sizes, self.config.reference)).strip()

    def __str__(self) -> str:
        return self.markdown()


def _entries(
    policy: Any, label: str | None, env: Mapping[str, Any] | None, burn_in_time: float | None
) -> list[Any]:
    many = isinstance(policy, Sequence) and not isinstance(policy, str)
    if many:
        if label is not None or env is not None or burn_in_time is not None:
            raise ConfigError(
                "score: label, env and burn_in_time apply to one policy; for several give "
                "each as {policy: ..., label: ..., env: ..., burn_in_time: ...}"
            )
        return list(policy)
    if label is None and env is None and burn_in_time is None:
        return [policy]
    entry: dict[str, Any] = {"policy": policy}
    if label is not None:
        entry["label"] = label
    if env is not None:
        entry["env"] = dict(env)
    if burn_in_time is not None:
        entry["burn_in_time"] = burn_in_time
    return [entry]


def _strip_seeds(sizes: Sequence[Any]) -> list[Any]:
    out = []
    for z in sizes:
        if isinstance(z, Mapping):
            z = {k: v for k, v in z.items() if k != "seeds"}
        out.append(z)
    return out


def score(
    policy: Any,
    task: str | None = None,
    *,
    seeds: Sequence[int] | None = None,
    sizes: Sequence[Any] | None = None,
    baselines: Sequence[Mapping[str, Any]] | None = None,
    reference: str | None = None,
    config: str | Path | None = None,
    overrides: Sequence[str] = (),
    label: str | None = None,
    env: Mapping[str, Any] | None = None,
    burn_in_time: float | None = None,
    workers: int = 1,
    output: str | Path | None = None,
    progress: bool = False,
) -> Leaderboard:
    """Score ``policy`` on a task's protocol, beside its baselines, on the same seeds.

    Args:
        policy: a callable ``obs (N, k) -> forces (N, 1)`` (float, force units), a factory
            whose first parameter is named ``env`` (called with each run's env), a spec
            string (``module:callable``, PPO run folder, law ``.json``), a mapping
            ``{policy, label, env, burn_in_time}``, or a list of these.
        task: ``"flock_v2"`` (default), ``"flock_v1"`` or ``"flock_v0"``: its evaluation
            config (:data:`TASK_EVAL_CONFIGS`). With ``config``, the config's task (a
            different ``task`` is an error).
        seeds: seeds for every size (default: the config's, per size).
        sizes: flock sizes (``3``, ``[64, 4, 4]``; default: the config's).
        baselines: built-in controller specs (default: the config's);
            ``[{"name": "marginal", "lam": 0.01}]`` keeps one.
        reference: label of the controller the differences are against and whose warm
            start the policy starts from (default: the config's, or the first of
            ``baselines`` when they do not hold it).
        config: an evaluation YAML instead of the task's.
        overrides: ``key=value`` overrides of the config (``episode.max_steps=2000``,
            ``thermalize.policy_time=50``).
        label: the policy's name in the table (one policy).
        env: env arguments the policy needs, e.g. ``{"features": ["nbr_speed"]}`` (one
            policy; observation-only arguments leave the dynamics alone).
        burn_in_time: the policy's burn-in (time units; default the config's
            ``thermalize.policy_time``, else ``max(min_time, marginal_time)``).
        workers: processes (a Python callable must then be picklable: a module-level
            function or class; a script needs the ``if __name__ == "__main__":`` guard,
            the processes are spawned).
        output: also write the full report there (``baselines.md``, CSVs, plot).
        progress: a progress bar on stderr.

    Returns:
        The :class:`Leaderboard` (``print`` it for the table).

    Raises:
        ConfigError: a bad argument, config key or spec (the message names it).
        PolicyError: the policy cannot be loaded or returns a bad output (wrong shape,
            a non-finite force).

    Example:
        A linear law ``f = 2 g (v0_i - |v_i|)`` with ``g = 0.1`` on ``flock_v2``
        (``v0 = 0.1``; observation columns 0 and 1 are ``|v_i| / v0_i`` and
        ``v0_i / v0``), two seeds per size:

        >>> from baselines.score import score
        >>> def ctrl(obs):
        ...     return 0.02 * obs[:, 1:2] * (1.0 - obs[:, 0:1])
        >>> board = score(ctrl, "flock_v2", seeds=[0, 1])  # doctest: +SKIP
        >>> print(board)  # doctest: +SKIP
        >>> board.row("ctrl")["diff"], board.row("ctrl")["se_paired"]  # doctest: +SKIP
    """
    if config is None:
        name = task or "flock_v2"
        if name not in TASK_EVAL_CONFIGS:
            raise ConfigError(f"task={name!r}: must be one of {sorted(TASK_EVAL_CONFIGS)}")
        config = TASK_EVAL_CONFIGS[name]
    data = load_yaml_mapping(resolve_config(config))
    apply_overrides(data, overrides)
    if task is not None and data.get("task", "flock_v0") != task:
        raise ConfigError(
            f"task={task!r} but {config} evaluates task={data.get('task', 'flock_v0')!r}; "
            "give one of them"
        )
    if baselines is not None:
        data["controllers"] = [dict(b) for b in baselines]
        labels = [controller_label(b) for b in data["controllers"]]
        names = [b.get("name") for b in data["controllers"]]
        if reference is None and data.get("reference") not in (*labels, *names):
            reference = labels[0] if labels else None
    if reference is not None:
        data["reference"] = reference
    if sizes is not None:
        data["sizes"] = list(sizes)
    if seeds is not None:
        data["seeds"] = [int(s) for s in seeds]
        data["sizes"] = _strip_seeds(data.get("sizes") or EvalConfig.sizes)
    if isinstance(workers, bool) or not isinstance(workers, int):
        raise ConfigError(f"workers={workers!r}: must be an integer >= 1")
    data["workers"] = workers
    data["policies"] = [*(data.get("policies") or ()), *_entries(policy, label, env, burn_in_time)]
    tmp = None
    if output is None:
        tmp = tempfile.TemporaryDirectory(prefix="flockenv-score-")
        data["output"] = tmp.name
    else:
        data["output"] = str(output)
    try:
        cfg = EvalConfig.from_dict(data)
        if cfg.workers > 1:
            _check_picklable(cfg.policies)
        t0 = time.perf_counter()
        records = run_all(cfg, progress=progress)
        wall = time.perf_counter() - t0
        labels = [controller_label(c) for c in cfg.controllers] + [p.label for p in cfg.policies]
        rows = aggregate(records, [z.label for z in cfg.sizes], labels)
        summary = summarize(rows, labels)
        board = leaderboard(records, rows, summary, cfg.reference)
        if output is not None:
            write_reports(cfg, records, wall)
    finally:
        if tmp is not None:
            tmp.cleanup()
    return Leaderboard(board, records, cfg, wall)


def _check_picklable(policies: Sequence[PolicySpec]) -> None:
    for p in policies:
        if p.kind != "object":
            continue
        try:
            pickle.dumps(p)
        except (pickle.PicklingError, AttributeError, TypeError) as exc:
            raise PolicyError(
                f"policy {p.label!r} cannot be sent to worker processes ({exc}); use "
                "workers=1, or a module-level function (or its module:callable spec)"
            ) from None


__all__ = ["TASK_EVAL_CONFIGS", "Leaderboard", "score"]
