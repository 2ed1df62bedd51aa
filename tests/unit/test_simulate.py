import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from flockenv.sim import ConfigError, SimConfig
from flockenv.simulate import (
    RunConfig,
    checkpoint_path,
    load_result,
    load_run_configs,
    read_meta,
    simulate,
)

ROOT = Path(__file__).resolve().parents[2]


def write_cfg(tmp_path, steps=3000, **run):
    cfg = {
        "sim": {"L": 5, "control": "marginal", "T": 0.1},
        "run": {
            "seed": 4,
            "steps": steps,
            "thermalize": 200,
            "sample_every": 50,
            "corr_every": 200,
            "checkpoint_every": 200,
            **run,
        },
    }
    p = tmp_path / "run.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


def arrays(path):
    res = load_result(path)
    res.pop("meta")
    return res


def assert_same_arrays(a, b):
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_output_is_self_describing(tmp_path):
    sim_cfg, run_cfg = load_run_configs(write_cfg(tmp_path), [f"run.output={tmp_path / 'o.npz'}"])
    out = simulate(sim_cfg, run_cfg, progress=False)
    res = load_result(out)
    meta = res["meta"]
    assert meta["format"] == "flockenv-simulate/1" and meta["N"] == 125
    assert SimConfig.from_dict(meta["sim"]) == sim_cfg
    assert set(meta["arrays"]) == set(res) - {"meta"}
    assert "flockenv" in meta["version"]
    n = run_cfg.steps // run_cfg.sample_every
    assert res["s"].shape == (n,) and res["nn_hist"].shape == (n, run_cfg.max_neighbours + 1)
    np.testing.assert_allclose(res["nn_hist"].sum(1), 1.0)
    assert res["corr_C"].shape == (run_cfg.steps // run_cfg.corr_every, len(res["corr_r"]))
    assert res["speed_hist"].sum(1).tolist() == [125] * len(res["corr_t"])
    np.testing.assert_allclose(res["t"], np.arange(1, n + 1) * run_cfg.sample_every * sim_cfg.dt)
    # The final snapshot seeds a new run.
    snap = SimConfig.from_dict({**meta["sim"], "init": "snapshot", "init_file": str(out)})
    from flockenv.sim import Simulation

    np.testing.assert_array_equal(Simulation(snap, seed=0).pos, res["pos"])


def test_finished_run_removes_a_killed_checkpoint_writers_temporary(tmp_path):
    # A kill -9 inside savez_atomic leaves ".<ckpt>.<pid>.<hex>.tmp.npz"; the run that
    # later finishes (resumed or not) must not leave it behind.
    cfg = write_cfg(tmp_path, steps=200)
    out = tmp_path / "run.npz"
    ckpt = checkpoint_path(out)
    stale = tmp_path / f".{ckpt.name}.999999.0badc0de.tmp.npz"
    stale.write_bytes(b"torn")
    simulate(*load_run_configs(cfg, [f"run.output={out}"]), progress=False)
    assert out.exists() and not stale.exists() and not ckpt.exists()


def test_resume_after_kill_is_identical(tmp_path):
    cfg = write_cfg(tmp_path, steps=20000)
    ref_cfg = load_run_configs(cfg, [f"run.output={tmp_path / 'ref.npz'}"])
    ref = simulate(*ref_cfg, progress=False)
    out = tmp_path / "killed.npz"
    ckpt = checkpoint_path(out)
    proc = subprocess.Popen(
        [sys.executable, "-m", "flockenv", "simulate", str(cfg), "--out", str(out), "--quiet"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    deadline = time.time() + 120
    while not ckpt.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.01)
    time.sleep(0.3)  # let it get past the first checkpoint, then kill without warning
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not out.exists(), "run finished before it could be killed: make it longer"
    assert ckpt.exists()
    done_at = int(np.load(ckpt)["state_step"])
    assert 0 < done_at < 20200
    resumed = simulate(*load_run_configs(cfg, [f"run.output={out}"]), progress=False)
    assert not ckpt.exists()
    assert_same_arrays(arrays(resumed), arrays(ref))


def test_sigterm_writes_checkpoint_and_exits_130(tmp_path):
    cfg = write_cfg(tmp_path, steps=400000, checkpoint_every=100000)
    out = tmp_path / "term.npz"
    proc = subprocess.Popen(
        [sys.executable, "-m", "flockenv", "simulate", str(cfg), "--out", str(out), "--quiet"],
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(3.0)  # imports + JIT cache load + some steps; far from the first checkpoint
    assert proc.poll() is None
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "resume" in err
    step = int(np.load(checkpoint_path(out))["state_step"])
    assert step % 50 == 0 and step > 0


def test_finished_output_is_not_recomputed_and_mismatch_raises(tmp_path):
    cfg = write_cfg(tmp_path, steps=400)
    sim_cfg, run_cfg = load_run_configs(cfg, [f"run.output={tmp_path / 'x.npz'}"])
    out = simulate(sim_cfg, run_cfg, progress=False)
    stamp = read_meta(out)["created"]
    mtime = out.stat().st_mtime_ns
    assert simulate(sim_cfg, run_cfg, progress=False) == out
    assert out.stat().st_mtime_ns == mtime and read_meta(out)["created"] == stamp
    with pytest.raises(ConfigError, match="output"):
        simulate(sim_cfg.replace(T=0.2), run_cfg, progress=False)


@pytest.mark.parametrize(
    "override,field",
    [
        ("run.steps=-5", "steps"),
        ("run.corr_every=70", "corr_every"),
        ("bogus=1", "bogus"),
        ("run.output=x.txt", "output"),
        ("T=-1", "T"),
    ],
)
def test_bad_run_config_names_field(tmp_path, override, field):
    with pytest.raises(ConfigError, match=field):
        load_run_configs(write_cfg(tmp_path), [override])


def test_cli_reports_config_errors(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "flockenv", "simulate", str(write_cfg(tmp_path)), "r_c=9"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert r.returncode == 2 and "r_c" in r.stderr


def test_default_yaml_equals_embedded_defaults():
    assert load_run_configs(ROOT / "configs" / "sim" / "default.yaml") == load_run_configs(None)
    sim_cfg, run_cfg = load_run_configs(None)
    assert sim_cfg.T / sim_cfg.v0**2 == pytest.approx(SimConfig().T / SimConfig().v0 ** 2)
    assert run_cfg.steps == RunConfig().steps


def test_unwritable_output_raises_before_any_step(tmp_path, monkeypatch):
    import flockenv.simulate as simulate_module

    def no_sim(*a, **k):
        raise AssertionError("computed before checking the output")

    monkeypatch.setattr(simulate_module, "Simulation", no_sim)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    sim_cfg, run_cfg = load_run_configs(write_cfg(tmp_path), [f"run.output={blocker / 'o.npz'}"])
    with pytest.raises(ConfigError, match="run.output.*not a folder"):
        simulate(sim_cfg, run_cfg, progress=False)
    (tmp_path / "dir.npz").mkdir()
    sim_cfg, run_cfg = load_run_configs(write_cfg(tmp_path), [f"run.output={tmp_path / 'dir.npz'}"])
    with pytest.raises(ConfigError, match="run.output.*is a folder"):
        simulate(sim_cfg, run_cfg, progress=False)


def test_output_without_run_output_is_named_after_the_config(tmp_path):
    assert load_run_configs(None)[1].output == "runs/default.npz"
    a = load_run_configs(write_cfg(tmp_path))[1].output
    b = load_run_configs(write_cfg(tmp_path), ["T=0.2"])[1].output
    assert a != b and a.startswith("runs/") and a != "runs/default.npz"


def test_an_output_or_checkpoint_of_other_code_is_recomputed(tmp_path, capsys):
    # Same parameters, another code key recorded (another engine version): the output is
    # not served but recomputed and replaced; a checkpoint of such a run is not continued.
    import json

    import numpy as np

    from flockenv.provenance import code_key
    from flockenv.sim import SimConfig
    from flockenv.simulate import RunConfig, checkpoint_path, load_result, simulate

    sim = SimConfig(L=3, T=0.01, dt=0.01)
    run = RunConfig(
        steps=40,
        thermalize=0,
        sample_every=10,
        corr_every=20,
        checkpoint_every=20,
        output=str(tmp_path / "r.npz"),
        seed=3,
    )
    path = simulate(sim, run, progress=False)
    want = load_result(path)
    assert want["meta"]["code"] == code_key("simulate")

    def forge(p):
        data = dict(np.load(p))
        meta = json.loads(str(data["meta"]))
        data["meta"] = np.array(json.dumps({**meta, "code": "0" * 24}))
        data["s"] = np.zeros_like(data["s"])
        np.savez(p, **data)

    forge(path)
    simulate(sim, run, progress=False)
    assert "computed by other code" in capsys.readouterr().err
    got = load_result(path)
    np.testing.assert_array_equal(got["s"], want["s"])
    assert got["meta"]["code"] == code_key("simulate")
    # An up-to-date output is returned untouched.
    mtime = path.stat().st_mtime_ns
    simulate(sim, run, progress=False)
    assert path.stat().st_mtime_ns == mtime
    # A foreign checkpoint: the run starts afresh and ends where an uninterrupted one does.
    path.rename(tmp_path / "keep.npz")
    ckpt = checkpoint_path(path)
    (tmp_path / "keep.npz").rename(ckpt)
    forge(ckpt)
    simulate(sim, run, progress=False)
    assert "starting the run afresh" in capsys.readouterr().err
    np.testing.assert_array_equal(load_result(path)["s"], want["s"])
