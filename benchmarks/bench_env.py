"""Env throughput: agent-steps/s of flock_v0's dict API and array path vs the raw engine.

For N = 64, 512, 4096 (L = 4, 8, 16), one physics step per env step (``substeps=1``)
and the linear baseline policy (g = 1), all in the same run:

* ``raw engine``: ``Simulation(control="linear")`` advanced in one ``step(n)`` call
  (the built-in law, no Python per step) -- the reference of the ratios;
* ``raw engine, step(1)``: the same, one Python call per step (what any env pays);
* ``array, lean``: ``step_array`` with observations ``[speed, ref_speed]`` and ``xi``
  refreshed every 1000 steps (what the baseline needs);
* ``array, default``: ``step_array`` with the default features (neighbour
  statistics) and ``xi`` every 50 steps (the default env);
* ``dict, lean`` / ``dict, default``: ``env.step(actions_dict)`` of the lean and
  the default env, time inside ``step`` only (the policy and the action dict are
  built outside the timer);
* ``dict floor``: building the five per-agent dicts from ready arrays (the part of
  the dict API no env can avoid).

Targets (issue 3): array path within 1.2x of the raw engine; dict API within 2x
of the dict floor (compared on the lean env: the default env's cost at large N is
the eq. 17 correlation length, O(N^2) every 50 steps, not the API). VMAS
``flocking`` (CPU) is timed if ``vmas`` is installed.

Run: ``python benchmarks/bench_env.py`` (``--quick`` for a short smoke run, ``--full``
for longer timings, ``--json out.json`` to save the numbers).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numba
import numpy as np

# `baselines` is a top-level folder of the repository: importable from its root.
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from baselines import LinearController  # noqa: E402
from flockenv.env import parallel_env  # noqa: E402
from flockenv.sim import SimConfig, Simulation  # noqa: E402

SIZES = (4, 8, 16)


def _steps_for(n: int, budget: float) -> int:
    # Aim at about `budget` seconds per measurement at ~2 M agent-steps/s.
    return int(max(50, min(20000, budget * 2e6 / n)))


def raw_engine(L: int, steps: int, per_step: bool) -> float:
    sim = Simulation(SimConfig(L=L, control="linear", g=1.0, T=0.01), seed=0)
    sim.step(20)
    t = time.perf_counter()
    if per_step:
        for _ in range(steps):
            sim.step(1)
    else:
        sim.step(steps)
    return sim.N * steps / (time.perf_counter() - t)


def array_path(L: int, steps: int, lean: bool) -> float:
    kw = dict(features=(), corr_every=1000) if lean else {}
    env = parallel_env(L=L, T=0.01, max_cycles=10**9, **kw)
    policy = LinearController(g=1.0)
    obs, _ = env.reset_array(seed=0)
    for _ in range(20):
        obs, *_ = env.step_array(policy(obs))
    t = time.perf_counter()
    for _ in range(steps):
        obs, *_ = env.step_array(policy(obs))
    return env.n_birds * steps / (time.perf_counter() - t)


def dict_api(L: int, steps: int, lean: bool) -> float:
    kw = dict(features=(), corr_every=1000) if lean else {}
    env = parallel_env(L=L, T=0.01, max_cycles=10**9, **kw)
    policy = LinearController(g=1.0)
    obs, _ = env.reset(seed=0)
    agents = list(env.agents)
    inside = 0.0
    for k in range(steps + 20):
        acts = dict(zip(agents, policy(np.stack([obs[a] for a in agents])), strict=True))
        t = time.perf_counter()
        obs, *_ = env.step(acts)
        if k >= 20:
            inside += time.perf_counter() - t
    return env.n_birds * steps / inside


def dict_floor(n: int, steps: int) -> float:
    agents = [f"bird_{i}" for i in range(n)]
    obs = np.zeros((n, 5), np.float32)
    rew = np.zeros(n)
    info = {"k": 0.0}
    t = time.perf_counter()
    for _ in range(steps):
        o = dict(zip(agents, obs, strict=True))
        r = dict(zip(agents, rew.tolist(), strict=True))
        te = dict.fromkeys(agents, False)
        tr = dict.fromkeys(agents, False)
        i = dict.fromkeys(agents, info)
        del o, r, te, tr, i
    return n * steps / (time.perf_counter() - t)


def vmas_flocking(n_agents: int = 64, steps: int = 100) -> dict | None:
    try:
        import torch
        import vmas
    except ImportError:
        return None
    torch.set_num_threads(1)
    best = None
    for envs in (1, 8, 64):
        env = vmas.make_env("flocking", num_envs=envs, device="cpu", n_agents=n_agents, seed=0)
        env.reset()
        acts = [env.get_random_action(a) for a in env.agents]
        t = time.perf_counter()
        for _ in range(steps):
            env.step(acts)
        rate = envs * n_agents * steps / (time.perf_counter() - t)
        if best is None or rate > best["rate"]:
            best = {"rate": rate, "num_envs": envs, "n_agents": n_agents}
    return best


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short smoke run")
    parser.add_argument(
        "--full", action="store_true", help="longer timings (benchmarks/run_all.py)"
    )
    parser.add_argument("--json", help="write the numbers to this file")
    args = parser.parse_args()
    budget = 0.3 if args.quick else 6.0 if args.full else 2.0
    rows = []
    for L in SIZES:
        n = L**3
        steps = _steps_for(n, budget)
        r = {
            "N": n,
            "steps": steps,
            "raw": raw_engine(L, steps, per_step=False),
            "raw_step1": raw_engine(L, steps, per_step=True),
            "array_lean": array_path(L, steps, lean=True),
            "array_default": array_path(L, steps, lean=False),
            "dict_lean": dict_api(L, max(20, steps // 4), lean=True),
            "dict_default": dict_api(L, max(20, steps // 4), lean=False),
            "floor": dict_floor(n, max(20, steps // 4)),
        }
        rows.append(r)
        print(
            json.dumps({k: round(v) if isinstance(v, float) else v for k, v in r.items()}),
            flush=True,
        )
    vm = None if args.quick else vmas_flocking()
    print(
        f"\nnumba threads: {numba.get_num_threads()}, {platform.processor() or platform.machine()}"
    )
    print(
        "\n| N | raw engine | raw step(1) | array lean | dict lean | array default "
        "| dict default | dict floor | raw/array lean | floor/dict lean |"
    )
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(
            f"| {r['N']} | {r['raw'] / 1e6:.2f} M | {r['raw_step1'] / 1e6:.2f} M | "
            f"{r['array_lean'] / 1e6:.2f} M | {r['dict_lean'] / 1e6:.2f} M | "
            f"{r['array_default'] / 1e6:.2f} M | {r['dict_default'] / 1e6:.2f} M | "
            f"{r['floor'] / 1e6:.2f} M | "
            f"{r['raw'] / r['array_lean']:.2f}x | {r['floor'] / r['dict_lean']:.2f}x |"
        )
    print("(agent-steps/s; ratios > 1 mean slower than the reference)")
    if vm is not None:
        print(
            f"\nVMAS flocking (CPU, torch 1 thread): {vm['rate'] / 1e3:.1f} k agent-steps/s "
            f"at num_envs={vm['num_envs']}, n_agents={vm['n_agents']}"
        )
    elif not args.quick:
        print("\nVMAS not installed: `pip install vmas` to add its flocking scenario.")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": rows, "vmas": vm, "threads": numba.get_num_threads()}, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
