"""The step driver ``run_metric``: one numba call per ``step(n)``, the per-step bits.

A metric Verlet flock's ``Simulation.step(n)`` with ``n >= SERIAL_MIN_STEPS`` runs in
one call of :func:`flockenv.sim.integrate.run_metric`: single-threaded for small flocks
and on one numba thread, on threads otherwise. Every way gives the trajectory of
``step(1)`` calls (the per-step threaded kernel) bit for bit, over list rebuilds.
"""

import numba
import numpy as np
import pytest

from flockenv.sim import SimConfig, Simulation, integrate
from flockenv.sim import simulation as simmod
from flockenv.sim.integrate import step_csr, step_csr_serial

TWO = numba.config.NUMBA_NUM_THREADS >= 2
needs_two = pytest.mark.skipif(not TWO, reason="one numba thread only: nothing to compare")


def _stepped(cfg, threads, calls, per_call, monkeypatch, seen):
    """``cfg``'s flock stepped ``calls`` times ``step(per_call)`` on ``threads`` threads.

    Each driver call is appended to ``seen`` as ``(n_steps, threaded)``.
    """
    driver = simmod.run_metric

    def counting(*args):
        seen.append((args[0], args[-1]))
        return driver(*args)

    monkeypatch.setattr(simmod, "run_metric", counting)
    old = numba.get_num_threads()
    try:
        numba.set_num_threads(threads)
        sim = Simulation(cfg, seed=5)
        for _ in range(calls):
            sim.step(per_call)
    finally:
        numba.set_num_threads(old)
        monkeypatch.undo()
    return sim


@needs_two
@pytest.mark.parametrize("box", [(64, 4, 4), (12, 12, 12)])
def test_one_thread_and_two_run_the_driver_with_the_per_step_trajectory(box, monkeypatch):
    cfg = SimConfig(box=box, control="marginal", lam=0.5, T=0.2, init="random")
    assert cfg.N > simmod.SERIAL_MAX_N
    seen: list = []
    one = _stepped(cfg, 1, 12, 10, monkeypatch, seen)
    assert seen == [(10, False)] * 12  # one thread: single-threaded
    seen.clear()
    two = _stepped(cfg, 2, 12, 10, monkeypatch, seen)
    assert seen == [(10, True)] * 12  # two threads: on threads
    seen.clear()
    per_step = _stepped(cfg, 2, 120, 1, monkeypatch, seen)
    assert seen == []  # step(1) is below SERIAL_MIN_STEPS: the per-step path
    assert per_step.n_rebuilds > 1
    for sim in (one, two):
        assert np.array_equal(sim.pos, per_step.pos) and np.array_equal(sim.vel, per_step.vel)
        assert sim.n_rebuilds == per_step.n_rebuilds
        assert sim.step_count == per_step.step_count == 120


def test_a_small_flock_steps_single_threaded_on_any_thread_count(monkeypatch):
    cfg = SimConfig(L=3, control="marginal", lam=0.5, T=0.2, init="random")
    assert cfg.N <= simmod.SERIAL_MAX_N
    seen: list = []
    _stepped(cfg, 2 if TWO else 1, 3, 10, monkeypatch, seen)
    assert seen == [(10, False)] * 3


@pytest.mark.parametrize(
    "kw", [dict(interaction="topological", n_c=6), dict(neighbours="brute")], ids=str
)
def test_topological_and_brute_flocks_step_per_step(kw, monkeypatch):
    cfg = SimConfig(L=4, control="marginal", lam=0.5, T=0.2, init="random", **kw)
    seen: list = []
    sim = _stepped(cfg, 1, 2, 10, monkeypatch, seen)
    assert seen == [] and sim.step_count == 20


def test_the_old_driver_name_warns_and_is_the_driver():
    with pytest.warns(DeprecationWarning, match="run_metric_serial is renamed run_metric"):
        old = integrate.run_metric_serial
    assert old is integrate.run_metric
    with pytest.raises(AttributeError):
        integrate.no_such_kernel  # noqa: B018


def test_the_driver_steps_with_the_kernels_of_one_body():
    assert step_csr_serial.py_func.__code__ is step_csr.py_func.__code__
    names = integrate.run_metric.py_func.__globals__
    assert names["step_csr_serial"] is step_csr_serial and names["step_csr"] is step_csr
