"""Ctrl-C / SIGTERM on a sweep: a clean stop, every finished run indexed once, and a rerun that
completes the sweep with the results of an uninterrupted one."""

import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from test_store_and_runner import _alive, _assert_same_results, _children, _raw_ids

import flockenv.simulate as simulate_mod
from flockenv.simulate import simulate
from flockenv.sweep import Store, run_sweep, sweep_from_dict
from flockenv.sweep.runner import _Backend, run_point_task


def _start(cfg, *extra):
    cmd = [sys.executable, "-m", "flockenv.sweep", str(cfg), "--workers", "1", "--quiet", *extra]
    proc = subprocess.Popen(
        cmd,
        start_new_session=True,  # its own process group, as a terminal's foreground job
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    return proc, cmd


def _wait_for_first_index_line(store, proc, timeout=60):
    index = Path(store, "index.jsonl")
    deadline = time.time() + timeout
    while time.time() < deadline and not (index.exists() and index.read_text().strip()):
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.02)


@pytest.mark.parametrize(
    "sig, to_group",
    [(signal.SIGINT, True), (signal.SIGTERM, False)],
    ids=["ctrl-c-to-the-process-group", "sigterm-to-the-driver-alone"],
)
def test_a_signal_stops_the_sweep_cleanly_and_the_rerun_completes_it(
    tmp_path, make_tiny, sig, to_group
):
    # Runs of ~0.5-1 s, checkpointed often: the signal lands while a run is in flight.
    data = make_tiny(tmp_path / "s", L=(5,), seeds=(0, 1), steps=6000, checkpoint_every=500)
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(data))
    spec = sweep_from_dict(data)
    proc, cmd = _start(cfg)
    _wait_for_first_index_line(spec.store, proc)
    workers = _children(proc.pid) if Path("/proc").is_dir() else []
    (os.killpg if to_group else os.kill)(proc.pid, sig)
    out, err = proc.communicate(timeout=60)

    assert proc.returncode == 130, err
    assert "Traceback" not in err and "Traceback" not in out
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err  # one line: counts and the command that resumes
    done_before = set(Store(spec.store).entries())
    n = len(spec.points)
    assert 1 <= len(done_before) < n, "the signal must land mid-sweep"
    assert f"stopped by {signal.Signals(sig).name}" in lines[0]
    assert f"{len(done_before)} of {n} runs finished, {n - len(done_before)} remain" in lines[0]
    assert lines[0].endswith(f"resume with: {shlex.join(cmd)}")
    # Each finished run indexed exactly once, and only finished runs.
    ids = _raw_ids(spec.store)
    assert len(ids) == len(set(ids)) == len(done_before)
    assert all(Store(spec.store).result_path(rid).exists() for rid in ids)
    # No worker outlives the driver (it was told to stop, not killed).
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.05)
    assert not [p for p in workers if _alive(p)]

    report = run_sweep(spec, workers=0, progress=False)
    assert report.ok and report.skipped == len(done_before) and not report.stopped
    assert sorted(_raw_ids(spec.store)) == sorted(p.run_id for p in spec.points)
    ref = sweep_from_dict({**data, "store": str(tmp_path / "ref")})
    run_sweep(ref, workers=0, progress=False)
    _assert_same_results(ref.store, spec.store, [p.run_id for p in spec.points])
    assert not [p for p in Path(spec.store, "results").iterdir() if "ckpt" in p.name]


def test_a_result_completed_while_the_driver_stops_is_indexed(tmp_path, make_tiny):
    # A backend whose first run reports back, then Ctrl-C reaches the driver, then a second
    # run completes its result file but never reports (as a worker finishing while the
    # driver stops): the driver must index both, once each, and nothing else.
    spec = sweep_from_dict(make_tiny(tmp_path / "s"))
    handler_before = signal.getsignal(signal.SIGINT)

    class StopAfterOne(_Backend):
        def run(self, points, store, threads, should_stop=None):
            p0, p1 = points[:2]
            yield p0, run_point_task(*_task(p0, store))
            os.kill(os.getpid(), signal.SIGINT)
            deadline = time.time() + 5
            while not should_stop() and time.time() < deadline:
                time.sleep(0.01)
            assert should_stop()
            simulate(p1.sim, p1.run, progress=False)  # the "worker" writes its result file

    def _task(p, store):
        from dataclasses import asdict

        return p.sim.to_dict(), asdict(p.run), str(store.log_path(p.run_id)), 1

    report = run_sweep(spec, backend=StopAfterOne(), progress=False, handle_signals=True)
    assert report.stopped_by == signal.SIGINT and report.stopped
    assert (report.ran, report.reindexed, report.finished, report.remaining) == (1, 1, 2, 2)
    assert report.ok
    assert signal.getsignal(signal.SIGINT) is handler_before  # handlers restored
    ids = _raw_ids(spec.store)
    assert len(ids) == len(set(ids)) == 2
    rerun = run_sweep(spec, workers=0, progress=False)
    assert (rerun.skipped, rerun.ran) == (2, 2)


@pytest.mark.parametrize("before_handler", [False, True], ids=["inside-simulate", "just-before"])
def test_in_process_ctrl_c_checkpoints_the_run_and_starts_no_other(
    tmp_path, make_tiny, monkeypatch, before_handler
):
    # workers=0: the run is in the driver. The second run gets SIGINT either inside
    # simulate (its own handler checkpoints) or just before simulate installs its handler
    # (the driver's handler sees it; the run is then nudged into a checkpoint instead of
    # running to its end).
    # Each run must outlast the driver's nudge interval (runner._NUDGE_S, 0.25 s) several
    # times over, or the run ends before the nudge reaches it: 200 000 steps of N = 125 take
    # ~2 s on one numba thread (20 000 took ~0.2 s once step batches ran in one numba call).
    data = make_tiny(tmp_path / "s", L=(5,), seeds=(0, 1), steps=200000, checkpoint_every=1000)
    spec = sweep_from_dict(data)
    entered = []

    class SignalOnSecondRun(simulate_mod._StopFlag):
        def __enter__(self):
            entered.append(1)
            if len(entered) == 2 and before_handler:
                os.kill(os.getpid(), signal.SIGINT)
            out = super().__enter__()
            if len(entered) == 2 and not before_handler:
                os.kill(os.getpid(), signal.SIGINT)
            return out

    monkeypatch.setattr(simulate_mod, "_StopFlag", SignalOnSecondRun)
    t0 = time.time()
    report = run_sweep(spec, workers=0, progress=False, handle_signals=True)
    monkeypatch.undo()
    assert report.stopped_by == signal.SIGINT
    assert report.ran == 1 and report.ok and len(report.interrupted) == 1
    assert len(entered) == 2  # no third run was started
    (rid,) = report.interrupted
    assert Store(spec.store).has_checkpoint(rid) and rid not in Store(spec.store).entries()
    assert "interrupted" in Store(spec.store).log_path(rid).read_text()
    assert time.time() - t0 < 30
    rerun = run_sweep(spec, workers=0, progress=False)
    assert rerun.ok and (rerun.skipped, rerun.ran) == (1, 3)
    assert "resuming from checkpoint" in Store(spec.store).log_path(rid).read_text()
    ref = sweep_from_dict({**data, "store": str(tmp_path / "ref")})
    run_sweep(ref, workers=0, progress=False)
    _assert_same_results(ref.store, spec.store, [rid])


def test_library_use_without_handlers_keeps_the_old_behaviour(tmp_path, make_tiny, monkeypatch):
    # run_sweep(handle_signals=False), the default: a RunInterrupted run is a failure and the
    # sweep goes on (what test_interrupted_run_resumes_from_checkpoint relies on).
    spec = sweep_from_dict(make_tiny(tmp_path / "s", seeds=(0,)))
    handler_before = signal.getsignal(signal.SIGINT)

    def interrupted(sim_cfg, run_cfg, **kw):
        raise simulate_mod.RunInterrupted("stopped")

    monkeypatch.setattr(simulate_mod, "simulate", interrupted)
    report = run_sweep(spec, workers=0, progress=False)
    assert not report.stopped and len(report.failed) == 2 and report.interrupted == []
    assert signal.getsignal(signal.SIGINT) is handler_before


@pytest.mark.parametrize(
    "orig, expected",
    [
        (["/v/bin/python", "/v/bin/flockenv", "--debug", "sweep"], "flockenv --debug sweep"),
        ([".venv/bin/python", "-m", "flockenv.sweep"], ".venv/bin/python -m flockenv.sweep"),
        (["pytest", "-q"], "flockenv sweep"),  # main(argv) called by other code
    ],
)
def test_resume_command_repeats_the_command_line(monkeypatch, orig, expected):
    from flockenv.sweep.cli import resume_command

    args = ["my sweep.yaml", "--workers", "2", "seed=3"]
    tail = args if orig[0] != "pytest" else []
    monkeypatch.setattr(sys, "orig_argv", [*orig, *tail])
    assert resume_command(args) == f"{expected} 'my sweep.yaml' --workers 2 seed=3"
