"""Cost of difference credit (``credit="difference"``) against team credit, same run.

For N = 64, 512, 4096 (cubes L = 4, 8, 16, density 1) two envs with the same state:
``credit="team"`` and ``credit="difference"``. Reported per N (best of ``repeat``
wall times, milliseconds):

* ``xi refresh``: ``env._refresh_xi()`` -- team: the all-pairs eq. (15) histogram +
  eq. (17); difference: the per-bird pair pass (:mod:`flockenv.observables.leave_one_out`)
  + ``xi`` of the flock and of the ``N`` flocks without one bird. Target: ratio <= 2.
* ``step``: one env step without a refresh (physics + observation + rewards; the
  difference step adds the per-step drift credit).
* the same refresh on one numba thread (the ``prange`` of the pair pass vs serial).

Usage::

    .venv/bin/python benchmarks/bench_credit.py [--quick | --full]
"""

from __future__ import annotations

import argparse
import math
import time

import numba
import numpy as np

from flockenv.env.flock import parallel_env


def _best(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _envs(L: int):
    kw = dict(L=L, T=0.05, corr_every=10**6, max_cycles=10**6)
    team, diff = parallel_env(**kw), parallel_env(credit="difference", **kw)
    team.reset_array(seed=0)
    diff.reset_array(seed=0)
    act = np.zeros(team.n_birds)
    for _ in range(20):  # leave the lattice: a fluctuating state (same in both)
        team.step_array(act)
        diff.step_array(act)
    return team, diff, act


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="N = 64, 512 only, few repeats")
    parser.add_argument("--full", action="store_true", help="more repeats")
    args = parser.parse_args()
    sides = (4, 8) if args.quick else (4, 8, 16)
    threads = numba.get_num_threads()
    print(f"numba threads: {threads} (and 1 for the serial columns)")
    head = (
        f"{'N':>6} {'team xi':>10} {'diff xi':>10} {'ratio':>6} {'team 1t':>10} "
        f"{'diff 1t':>10} {'ratio':>6} {'team step':>10} {'diff step':>10}"
    )
    print(head + "\n" + "-" * len(head))
    for L in sides:
        team, diff, act = _envs(L)
        n = team.n_birds
        repeat = 3 if args.quick else (10 if args.full else 5) if n >= 4096 else 30
        team._refresh_xi()  # compile
        diff._refresh_xi()
        t_team = _best(team._refresh_xi, repeat)
        t_diff = _best(diff._refresh_xi, repeat)
        numba.set_num_threads(1)
        try:
            t_team1 = _best(team._refresh_xi, repeat)
            t_diff1 = _best(diff._refresh_xi, repeat)
        finally:
            numba.set_num_threads(threads)
        s_team = _best(lambda e=team, a=act: e.step_array(a), repeat)
        s_diff = _best(lambda e=diff, a=act: e.step_array(a), repeat)
        ms = 1e3
        print(
            f"{n:>6} {t_team * ms:>10.3f} {t_diff * ms:>10.3f} {t_diff / t_team:>6.2f} "
            f"{t_team1 * ms:>10.3f} {t_diff1 * ms:>10.3f} {t_diff1 / t_team1:>6.2f} "
            f"{s_team * ms:>10.3f} {s_diff * ms:>10.3f}"
        )
    print("(ms, best of repeats; xi: one refresh; step: one env step without a refresh)")


if __name__ == "__main__":
    main()
