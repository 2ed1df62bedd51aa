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
* a second table for RL-sized flocks (N = 27, 64, 125): one refresh with the exact pair
  kernels' single-threaded compilations (``correlation.SERIAL_MAX_N``, the default)
  against the threaded ones, interleaved medians, for both credits.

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
    small_flocks(reps=5 if args.quick else 15)


def _median_interleaved(variants: dict, reps: int, calls: int) -> dict:
    times: dict = {k: [] for k in variants}
    for _ in range(reps):
        for name, fn in variants.items():
            t0 = time.perf_counter()
            for _ in range(calls):
                fn()
            times[name].append((time.perf_counter() - t0) / calls)
    return {k: float(np.median(v)) for k, v in times.items()}


def small_flocks(reps: int) -> None:
    """The xi refresh of RL-sized flocks: the serial pair kernels against the threaded ones.

    Flocks up to ``correlation.SERIAL_MAX_N`` birds run the single-threaded
    compilations of the exact pair kernels (same bits); the baseline is the same
    refresh with the threshold set to 0 (every flock threaded), interleaved in one run.
    """
    import flockenv.observables.correlation as corr_mod

    limit = corr_mod.SERIAL_MAX_N

    def with_limit(fn, value):
        def go():
            corr_mod.SERIAL_MAX_N = value  # read by correlation._serial_pairs
            try:
                fn()
            finally:
                corr_mod.SERIAL_MAX_N = limit

        return go

    print(f"\nsmall flocks: one xi refresh (us, median of {reps} interleaved), serial kernels")
    print(f"up to N = {limit} against the threaded ones, {numba.get_num_threads()} numba threads")
    head = f"{'N':>6} {'credit':>10} {'threaded':>10} {'serial':>10} {'ratio':>6}"
    print(head + "\n" + "-" * len(head))
    for L in (3, 4, 5):
        team, diff, _ = _envs(L)
        for name, env in (("team", team), ("difference", diff)):
            variants = {
                "threaded": with_limit(env._refresh_xi, 0),
                "serial": with_limit(env._refresh_xi, limit),
            }
            for fn in variants.values():
                fn()  # compile both
            med = _median_interleaved(variants, reps, calls=50)
            t, s = med["threaded"] * 1e6, med["serial"] * 1e6
            print(f"{team.n_birds:>6} {name:>10} {t:>10.1f} {s:>10.1f} {t / s:>5.2f}x")


if __name__ == "__main__":
    main()
