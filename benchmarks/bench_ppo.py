"""PPO throughput: agent-steps/s of the native SB3 adapter vs the SuperSuit path.

For N = 64 and 512 (flock ``L = 4`` and ``L = 8``, default observation features,
``substeps = 10``, ``max_cycles = 128`` so that auto-resets fall inside the timed
windows), two ways of giving Stable-Baselines3 one slot per bird (parameter
sharing), built and measured in the same run:

* ``native``: :class:`flockenv.wrappers.FlockVecEnv` (one ``step_array`` per step);
* ``SuperSuit`` (the reference of the ratios): ``pettingzoo_env_to_vec_env_v1`` +
  ``concat_vec_envs_v1(..., num_vec_envs=1, num_cpus=0,
  base_class="stable_baselines3")`` on ``flock_v0.parallel_env`` (the dict API).
  It is left unseeded: ``PPO(seed=...)`` crashes on it (no ``seed`` method).

Two measurements per path and size:

* ``collect``: random actions (standard normal, like PPO's initial policy) through
  ``venv.step``, no policy, best of 3 repeats;
* ``PPO``: wall time of ``model.learn(total_timesteps)`` for SB3 PPO ``MlpPolicy``
  (torch on 1 thread, ``n_steps = 64``, ``batch_size = 2048``, ``n_epochs = 2``),
  collection and update together, after a warm-up ``learn`` of one rollout (numba
  compilation, torch first calls).

A path that fails outright at some size is reported as failed in the table.

A second table measures the native path under each ``credit`` (``"team"``, the
reference of its ratios, ``"difference"`` and ``"impulse"``; ``corr_method="exact"``, the
default ``xi`` cadence of ``corr_every = 50`` env steps): the per-bird credits add the
leave-one-out pair pass at every ``xi`` refresh and run each flock's own ``step_array``
(the vectorised step serves team credit only).
Ratios ``native / SuperSuit`` > 1 mean the native adapter is faster.

Run: ``python benchmarks/bench_ppo.py`` (``--quick`` for a < 1 min smoke run,
``--json out.json`` to save the numbers). Set ``NUMBA_NUM_THREADS=1`` on a shared box.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import stable_baselines3  # noqa: E402

try:  # the `bench` extra; without it the SuperSuit column reports the missing package
    import supersuit
except ImportError:  # pragma: no cover - depends on the install
    supersuit = None
from stable_baselines3 import PPO  # noqa: E402

from flockenv import flock_v0  # noqa: E402
from flockenv.wrappers import FlockVecEnv  # noqa: E402

SIZES = (4, 8)
ENV_KW: dict[str, Any] = {"substeps": 10, "max_cycles": 128}
PPO_KW: dict[str, Any] = {"n_steps": 64, "batch_size": 2048, "n_epochs": 2, "verbose": 0}


def make_native(L: int) -> FlockVecEnv:
    return FlockVecEnv([{"L": L, **ENV_KW}], seed=0)


def make_credit(L: int, credit: str) -> FlockVecEnv:
    return FlockVecEnv([{"L": L, **ENV_KW, "credit": credit, "corr_method": "exact"}], seed=0)


def make_supersuit(L: int):
    env = flock_v0.parallel_env(L=L, **ENV_KW)
    if supersuit is None:
        raise ImportError("supersuit is not installed (pip install -e '.[bench]')")
    venv = supersuit.pettingzoo_env_to_vec_env_v1(env)
    return supersuit.concat_vec_envs_v1(venv, 1, num_cpus=0, base_class="stable_baselines3")


def collect_rate(venv, steps: int, repeats: int) -> float:
    """Best agent-steps/s of ``steps`` random-action ``venv.step`` calls."""
    n = venv.num_envs
    actions = np.clip(np.random.default_rng(0).standard_normal((steps, n, 1)), -5, 5)
    actions = actions.astype(np.float32)
    venv.reset()
    for a in actions[:5]:  # warm-up: numba compilation, first neighbour lists
        venv.step(a)
    best = 0.0
    for _ in range(repeats):
        t = time.perf_counter()
        for a in actions:
            venv.step(a)
        best = max(best, n * steps / (time.perf_counter() - t))
    return best


def ppo_rate(venv, rollouts: int, seed: int | None) -> float:
    """Agent-steps/s of ``PPO.learn`` over ``rollouts`` rollouts (after a warm-up one)."""
    torch.manual_seed(0)
    model = PPO("MlpPolicy", venv, seed=seed, device="cpu", **PPO_KW)
    per_rollout = PPO_KW["n_steps"] * venv.num_envs
    model.learn(per_rollout)
    done = model.num_timesteps
    t = time.perf_counter()
    model.learn(rollouts * per_rollout, reset_num_timesteps=False)
    return (model.num_timesteps - done) / (time.perf_counter() - t)


def measure(make: Callable[[], Any], fn: Callable[[Any], float]) -> dict[str, Any]:
    """Run ``fn`` on a fresh vec env; a failure is recorded, not raised."""
    venv = None
    try:
        venv = make()
        return {"rate": fn(venv)}
    except Exception as exc:  # noqa: BLE001 - the table reports any failure
        traceback.print_exc()
        return {"rate": None, "error": f"{type(exc).__name__}: {exc}"[:120]}
    finally:
        if venv is not None:
            venv.close()  # SuperSuit vec envs can hang at exit without close()


def _fmt(m: dict[str, Any]) -> str:
    if m["rate"] is None:
        return f"failed ({m['error'].split(':')[0]})"
    return f"{m['rate'] / 1e3:.1f} k"


def _ratio(a: dict[str, Any], b: dict[str, Any]) -> str:
    if a["rate"] is None or b["rate"] is None:
        return "n/a"
    return f"{a['rate'] / b['rate']:.2f}x"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run (< 1 min)")
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args()
    torch.set_num_threads(1)
    rollouts = 1 if args.quick else 8
    repeats = 1 if args.quick else 3
    rows = []
    for L in SIZES:
        n = L**3
        steps = 30 if args.quick else max(200, 256_000 // n)
        paths = {
            "native": (lambda L=L: make_native(L), 0),
            "supersuit": (lambda L=L: make_supersuit(L), None),
        }
        row: dict[str, Any] = {"N": n, "collect_steps": steps, "ppo_rollouts": rollouts}
        for name, (make, seed) in paths.items():
            row[f"collect_{name}"] = measure(make, lambda v, k=steps: collect_rate(v, k, repeats))
            row[f"ppo_{name}"] = measure(make, lambda v, s=seed: ppo_rate(v, rollouts, s))
        rows.append(row)
        print(json.dumps(row), flush=True)
    print(
        f"\nnumba threads: {numba.get_num_threads()}, torch threads: {torch.get_num_threads()}, "
        f"SB3 {stable_baselines3.__version__}, "
        f"SuperSuit {getattr(supersuit, '__version__', 'not installed')}, "
        f"{platform.processor() or platform.machine()}"
    )
    print(f"PPO: {PPO_KW}; env: default features, {ENV_KW}")
    print(
        "\n| N | collect native | collect SuperSuit | native/SuperSuit "
        "| PPO native | PPO SuperSuit | native/SuperSuit |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        cn, cs, pn, ps = (
            r[k] for k in ("collect_native", "collect_supersuit", "ppo_native", "ppo_supersuit")
        )
        print(
            f"| {r['N']} | {_fmt(cn)} | {_fmt(cs)} | {_ratio(cn, cs)} "
            f"| {_fmt(pn)} | {_fmt(ps)} | {_ratio(pn, ps)} |"
        )
    print("(agent-steps/s; ratios > 1 mean the native adapter is faster)")
    credit_rows = []
    for L in SIZES:
        n = L**3
        steps = 30 if args.quick else max(200, 256_000 // n)
        row = {"N": n}
        for credit in ("team", "difference", "impulse"):
            make = lambda L=L, c=credit: make_credit(L, c)  # noqa: E731
            row[f"collect_{credit}"] = measure(make, lambda v, k=steps: collect_rate(v, k, repeats))
            row[f"ppo_{credit}"] = measure(make, lambda v: ppo_rate(v, rollouts, 0))
        credit_rows.append(row)
        print(json.dumps(row), flush=True)
    print("\n| N | credit | collect | vs team | PPO | vs team |")
    print("|---:|---|---:|---:|---:|---:|")
    for r in credit_rows:
        for credit in ("team", "difference", "impulse"):
            c, p = r[f"collect_{credit}"], r[f"ppo_{credit}"]
            print(
                f"| {r['N']} | {credit} | {_fmt(c)} | {_ratio(c, r['collect_team'])} "
                f"| {_fmt(p)} | {_ratio(p, r['ppo_team'])} |"
            )
    print("(native adapter, agent-steps/s; corr_method='exact', xi every 50 env steps)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(
                {
                    "rows": rows,
                    "credit_rows": credit_rows,
                    "ppo": PPO_KW,
                    "env": ENV_KW,
                    "threads": numba.get_num_threads(),
                },
                fh,
                indent=1,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
