"""``flockenv train``: SIGINT/SIGTERM write a checkpoint and exit 130; bad sizes are one line."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.train import run as train_run
from flockenv import cli

ROOT = Path(__file__).resolve().parents[2]
SMOKE = ROOT / "configs" / "train" / "smoke.yaml"
#: One rollout of the smoke config: 10 steps x 63 birds (N = 27 and 36).
ROLLOUT = 630


def _signal_after_first_rollout(monkeypatch, sig):
    """Send ``sig`` to this process when the first rollout has ended (a real signal)."""
    make = train_run._make_callback
    sent = []

    def wrapped(*args, **kwargs):
        callback = make(*args, **kwargs)
        end = callback._on_rollout_end

        def on_rollout_end():
            end()
            if not sent:
                sent.append(callback.model.num_timesteps)
                os.kill(os.getpid(), sig)

        callback._on_rollout_end = on_rollout_end
        return callback

    monkeypatch.setattr(train_run, "_make_callback", wrapped)
    return sent


def _argv(out, total=3 * ROLLOUT):
    # checkpoint_every past the end: the only checkpoint is the one the signal writes.
    return [str(SMOKE), f"total_timesteps={total}", "checkpoint_every=1e6", "--out", str(out)]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_writes_a_checkpoint_exits_130_and_rerun_resumes(tmp_path, monkeypatch, capsys, sig):
    out = tmp_path / "run"
    sent = _signal_after_first_rollout(monkeypatch, sig)
    before = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    rc = cli.main(["train", *_argv(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 130, err
    assert sent == [ROLLOUT]
    # The handlers are put back.
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
    ckpt = out / "checkpoints" / f"ckpt_{ROLLOUT}.zip"
    last = err.strip().splitlines()[-1]
    assert last == (
        f"flockenv train: interrupted at {ROLLOUT} agent-steps; checkpoint {ckpt} written; "
        "rerun the same command to resume"
    )
    # The checkpoint holds the trained rollout only (the unfinished one is not counted).
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == [ckpt.name]
    assert json.loads((out / "run.json").read_text())["timesteps_done"] == ROLLOUT
    assert not (out / "model.zip").exists()

    monkeypatch.undo()  # no more signals
    rc = cli.main(["train", *_argv(out), "--quiet"])
    cap = capsys.readouterr()
    assert rc == 0, cap.err
    assert f"resuming from {ckpt} ({ROLLOUT} agent-steps)" in cap.err
    meta = json.loads((out / "run.json").read_text())
    assert meta["timesteps_done"] == 3 * ROLLOUT and (out / "model.zip").exists()


@pytest.fixture
def python_sigint_handler():
    """Python's own SIGINT handler (``KeyboardInterrupt``) for one test, then the old one.

    A process started as a background job of a shell without job control (``cmd &`` in a
    script, as a CI runner may start the tests) inherits SIGINT *ignored*, and Python then
    installs no handler of its own: a SIGINT is dropped and nothing raises.
    """
    old = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, old)


@pytest.mark.usefixtures("python_sigint_handler")
def test_without_signal_handling_ctrl_c_is_a_keyboard_interrupt(tmp_path, monkeypatch):
    _signal_after_first_rollout(monkeypatch, signal.SIGINT)
    cfg = train_run.load_config(SMOKE, ["total_timesteps=1890", f"output={tmp_path / 'r'}"])
    with pytest.raises(KeyboardInterrupt):
        train_run.train(cfg, progress=False, handle_signals=False)


@pytest.mark.slow
def test_real_process_sigint_after_first_rollout(tmp_path):
    # What a user's Ctrl-C does: the process gets SIGINT once the first rollout is logged.
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "flockenv", "train", *_argv(out, total=50 * ROLLOUT)]
    env = {**os.environ, "NUMBA_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(
        [*cmd, "--quiet"], cwd=tmp_path, env=env, stderr=subprocess.PIPE, text=True
    )
    try:
        episodes = out / "episodes.csv"
        deadline = time.monotonic() + 240
        logged = False
        while not logged and time.monotonic() < deadline and proc.poll() is None:
            logged = episodes.exists() and len(episodes.read_text().splitlines()) > 1
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()
        assert logged, "no rollout logged within 240 s"
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    line = err.strip().splitlines()[-1]
    assert line.startswith("flockenv train: interrupted at ") and "rerun the same command" in line
    steps = json.loads((out / "run.json").read_text())["timesteps_done"]
    assert steps % ROLLOUT == 0 and steps >= ROLLOUT
    assert (out / "checkpoints" / f"ckpt_{steps}.zip").is_file()


# --------------------------------------------------- a bad size is one line (not a TypeError)
@pytest.mark.parametrize(
    "override, needles",
    [
        ("sizes=3", ["sizes=3: must be a list of training flock sizes", "e.g. sizes=[3]"]),
        ("sizes=[a]", ["sizes[0]='a'", "cube side L (an integer) or a box [L1, L2, L3]"]),
        ("sizes=[3.5]", ["sizes[0]=3.5"]),
        ("sizes=[[4,4]]", ["sizes[0]=[4, 4]: a box is a list of three sides"]),
        ("numba_threads=[1]", ["numba_threads=[1]: must be an integer >= 1"]),
        ("total_timesteps=[1]", ["total_timesteps=[1]: must be a number >= 1"]),
        ("actor_features=3", ["actor_features=3: must be a list of feature names"]),
        ("output=[1]", ["output=[1]: must be a path"]),
    ],
)
def test_bad_top_level_value_is_a_one_line_config_error(capsys, tmp_path, override, needles):
    out = [] if override.startswith("output=") else ["--out", str(tmp_path / "t")]
    rc = cli.main(["train", str(SMOKE), override, *out, "--quiet"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("flockenv train: configuration error: "), err
    for needle in needles:
        assert needle in lines[0], err
    assert not (tmp_path / "t").exists()  # nothing written


def test_experiment_reports_an_interrupted_training_stage(tmp_path, monkeypatch, capsys):
    from agents import experiment

    ckpt = tmp_path / "x" / "train" / "checkpoints" / "ckpt_630.zip"

    def stopped(cfg, progress=True, resume=True, handle_signals=True):
        raise train_run.TrainInterrupted(630, ckpt)

    monkeypatch.setattr(train_run, "train", stopped)
    cfg = ROOT / "tests" / "configs" / "experiment" / "smoke.yaml"
    rc = experiment.main([str(cfg), "--out", str(tmp_path / "x"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 130
    assert err == (
        f"flockenv experiment: stage 'train' interrupted at 630 agent-steps; checkpoint {ckpt} "
        "written; rerun the same command to resume"
    )
