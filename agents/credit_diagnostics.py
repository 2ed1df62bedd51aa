r"""Credit diagnostics: what a per-bird reward can and cannot tell a bird about its action.

Two measurements on the ``flock_v1`` task under marginal control
(``python -m agents.credit_diagnostics``, ``docs/figures/learning_v1/``):

**Kick response** (:func:`kick_response`, ``kick_response.csv``): how long a bird's own speed
change stays its own. The removal counterfactual of difference credit sees the bird's
*current* state; the team objective sees the group speed. Paired runs: the same env, seed
and controller twice (the noise is counter-based per bird, so both runs draw the same
numbers), and in the second run bird 0's force raised by ``kick / h`` for one decision
(``h = substeps * dt``: its speed gains ``kick``). Per decision ``k`` after the kick,
averaged over seeds, in units of the kick:

* ``own`` = ``[(|v_0| - s)_kicked - (|v_0| - s)_plain] / kick``: what bird 0 still
  carries of it (what removal credit sees);
* ``group`` = ``N [s_kicked - s_plain] / kick``: what the flock still carries of it
  (what the drift term of the team reward sees).

The alignment term ``-J sum_j n_ij (v_i - v_j)`` conserves ``sum_j v_j``, so ``group``
starts at 1 and decays only through the speed control of all birds, while ``own``
relaxes at the alignment rate ``~ J n_c``.

**Credit spread** (:func:`credit_spread`, ``credit_spread.csv``): the standard deviation
over birds of each part of the per-bird reward (``credit_corr``, ``credit_drift`` of the
env's infos) on thermalised flocks, i.e. how much of a bird's reward differs from its
flockmates' at one step; averaged over steps and seeds.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

#: The env settings of the measurement: the PPO training env of ``flock_v1``
#: (``configs/train/flock_v1_difference.yaml``: 10 physics steps per decision, warm start
#: under marginal ``lam = 0.01``), ``xi`` not needed.
ENV_DEFAULTS: dict[str, Any] = {
    "substeps": 10,
    "corr_every": 10**6,
    "corr_method": "exact",
    "warm_start": "marginal",
    "warm_start_lam": 0.01,
    "warm_start_time": 200.0,
    "n_snapshots": 1,
    "features": [],
}


def kick_response(
    box: Sequence[int],
    seeds: Sequence[int],
    decisions: int = 300,
    kick: float = 0.005,
    lam: float = 0.01,
    env_kwargs: dict[str, Any] | None = None,
) -> list[dict[str, float]]:
    """Mean response of bird 0's own offset and of ``N`` x the group speed to one kick.

    Args:
        box: flock box (sides, lattice spacing 1).
        seeds: paired-run seeds (each gives one plain and one kicked run).
        decisions: env steps recorded after the kick (the kick is in the first).
        kick: speed given to bird 0 (length/time; 0.005 = 5 % of ``flock_v1``'s ``v0``).
        lam: the marginal controller every bird runs (1/time).
        env_kwargs: overrides of :data:`ENV_DEFAULTS` (``flockenv.flock_v1`` env options).

    Returns:
        One row per decision: ``decision, t`` (time since the kick began), ``own, own_se,
        group, group_se`` (means over seeds and their standard errors; units of ``kick``).

    Raises:
        ValueError: fewer than 2 seeds, ``decisions < 1`` or ``kick <= 0``.
    """
    from baselines import MarginalController
    from flockenv import flock_v1

    if len(seeds) < 2 or decisions < 1 or not kick > 0:
        raise ValueError(
            f"kick_response: needs >= 2 seeds, decisions >= 1 and kick > 0; got "
            f"{len(seeds)} seeds, decisions={decisions}, kick={kick}"
        )
    kw = {**ENV_DEFAULTS, **(env_kwargs or {}), "box": tuple(int(b) for b in box)}
    kw["max_cycles"] = decisions + 1
    per_seed = []
    h = 0.0
    for seed in seeds:
        runs = []
        for k_scale in (0.0, 1.0):
            env = flock_v1.parallel_env(**kw)
            h = env.config.substeps * env.config.dt
            obs, _ = env.reset_array(seed=int(seed))
            pol = MarginalController(lam, v0=env.config.v0)
            rows = np.empty((decisions, 2))
            for k in range(decisions):
                a = pol(obs)
                if k == 0:
                    a[0, 0] += k_scale * kick / h
                obs, *_ = env.step_array(a)
                sp = np.sqrt(np.einsum("ij,ij->i", env.sim.vel, env.sim.vel))
                rows[k] = sp[0] - sp.mean(), sp.mean()
            runs.append(rows)
        diff = (runs[1] - runs[0]) / kick
        diff[:, 1] *= env.n_birds
        per_seed.append(diff)
    arr = np.array(per_seed)  # (seeds, decisions, 2)
    mean = arr.mean(axis=0)
    se = arr.std(axis=0, ddof=1) / np.sqrt(arr.shape[0])
    return [
        {
            "decision": k + 1,
            "t": (k + 1) * h,
            "own": float(mean[k, 0]),
            "own_se": float(se[k, 0]),
            "group": float(mean[k, 1]),
            "group_se": float(se[k, 1]),
        }
        for k in range(decisions)
    ]


def credit_spread(
    box: Sequence[int],
    seeds: Sequence[int],
    credit: str = "difference",
    steps: int = 100,
    lam: float = 0.01,
    env_kwargs: dict[str, Any] | None = None,
) -> dict[str, float]:
    """Bird-to-bird spread of the two parts of the per-bird reward under ``credit``.

    Every bird runs marginal control ``lam`` from the warm start; ``xi`` (and with it the
    correlation part) is refreshed every env step here, so every step is a fresh sample.

    Args:
        box: flock box.
        seeds: episode seeds.
        credit: ``"difference"`` or ``"impulse"``.
        steps: env steps per seed.
        lam: the marginal controller's amplitude (1/time).
        env_kwargs: overrides of :data:`ENV_DEFAULTS`.

    Returns:
        ``corr_sd, drift_sd`` (mean over steps and seeds of the standard deviation over
        birds of ``credit_corr`` and ``credit_drift``), ``corr_mean, drift_mean`` (their
        means over birds, steps and seeds), ``N``.

    Raises:
        ValueError: ``credit`` is ``"team"`` (no per-bird parts) or ``steps < 1``.
    """
    from baselines import MarginalController
    from flockenv import flock_v1

    if credit == "team" or steps < 1 or not seeds:
        raise ValueError(
            f"credit_spread: needs a per-bird credit ('difference', 'impulse'), steps >= 1 "
            f"and seeds; got credit={credit!r}, steps={steps}, {len(seeds)} seeds"
        )
    kw = {**ENV_DEFAULTS, **(env_kwargs or {}), "box": tuple(int(b) for b in box)}
    kw.update(credit=credit, corr_every=1, max_cycles=steps + 1)
    corr_sd, drift_sd, corr_m, drift_m = [], [], [], []
    n = 0
    for seed in seeds:
        env = flock_v1.parallel_env(**kw)
        n = env.n_birds
        obs, _ = env.reset_array(seed=int(seed))
        pol = MarginalController(lam, v0=env.config.v0)
        for _ in range(steps):
            obs, _, _, _, info = env.step_array(pol(obs))
            c, d = np.asarray(info["credit_corr"]), np.asarray(info["credit_drift"])
            corr_sd.append(c.std())
            drift_sd.append(d.std())
            corr_m.append(c.mean())
            drift_m.append(d.mean())
    return {
        "N": n,
        "corr_sd": float(np.mean(corr_sd)),
        "drift_sd": float(np.mean(drift_sd)),
        "corr_mean": float(np.mean(corr_m)),
        "drift_mean": float(np.mean(drift_m)),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m agents.credit_diagnostics [--out DIR]``: both measurements, both sizes."""
    from flockenv.paper.reproduce import write_csv

    p = argparse.ArgumentParser(
        prog="python -m agents.credit_diagnostics", description=__doc__.split("\n")[0]
    )
    p.add_argument("--out", default="docs/figures/learning_v1", help="output folder")
    p.add_argument("--seeds", type=int, default=6, help="paired runs per size")
    p.add_argument("--decisions", type=int, default=300, help="env steps after the kick")
    p.add_argument("--spread-steps", type=int, default=100, help="env steps per spread seed")
    args = p.parse_args(argv)
    rows = []
    for box in ((3, 3, 3), (64, 4, 4)):
        res = kick_response(box, range(args.seeds), args.decisions)
        label = "x".join(str(b) for b in box)
        rows += [{"box": label, **r} for r in res]
        for r in res:
            if r["decision"] in (1, 2, 5, 10, 100, 300):
                print(
                    f"{label}: t = {r['t']:5.1f}: own {r['own']:+.3f} +- {r['own_se']:.3f}, "
                    f"N x group {r['group']:+.3f} +- {r['group_se']:.3f}"
                )
    header = (
        f"# Paired-run response to one speed kick of 5 % of v0 given to bird 0 (flock_v1, "
        f"marginal lam = 0.01 for every bird, {args.seeds} seeds): own = what the bird "
        "still carries (|v_0| - s), group = N x the group-speed change; units of the kick"
    )
    path = write_csv(Path(args.out) / "kick_response.csv", rows, header)
    print(f"wrote {path}")
    spread = []
    for box in ((3, 3, 3), (64, 4, 4)):
        label = "x".join(str(b) for b in box)
        for credit in ("difference", "impulse"):
            res = credit_spread(box, range(min(args.seeds, 3)), credit, steps=args.spread_steps)
            spread.append({"box": label, "credit": credit, **res})
            print(
                f"{label} {credit}: sd over birds: corr part {res['corr_sd']:.3f}, "
                f"drift part {res['drift_sd']:.3f}"
            )
    header = (
        "# Standard deviation over birds of the two parts of the per-bird reward on thermalised "
        "flock_v1 flocks under marginal lam = 0.01 (xi refreshed every env step), mean over "
        "steps and seeds"
    )
    path = write_csv(Path(args.out) / "credit_spread.csv", spread, header)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
