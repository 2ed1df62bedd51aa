import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

import flockenv.simulate as simulate_mod
from flockenv.simulate import load_result
from flockenv.sweep import Store, run_sweep, sweep_from_dict

ARRAYS = ("s", "xi", "phi", "speed_std", "corr_C", "speed_hist", "pos", "vel")


def _assert_same_results(store_a, store_b, run_ids):
    for rid in run_ids:
        a = load_result(Store(store_a).result_path(rid))
        b = load_result(Store(store_b).result_path(rid))
        for k in ARRAYS:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{rid}:{k}")


def _raw_ids(store):
    ids = []
    for line in Path(store, "index.jsonl").read_text().splitlines():
        try:
            ids.append(json.loads(line)["run_id"])
        except (json.JSONDecodeError, KeyError):
            pass
    return ids


def test_store_ignores_a_truncated_line_and_never_appends_twice(tmp_path):
    from flockenv.provenance import code_key

    code = code_key("simulate")
    st = Store(tmp_path)
    assert st.append({"run_id": "a", "x": 1, "code": code})
    assert not st.append({"run_id": "a", "x": 2, "code": code})  # already indexed
    with open(st.index_path, "a") as fh:
        fh.write('{"run_id": "b", "x"')  # kill -9 mid-write
    assert set(st.entries()) == {"a"}
    assert st.append({"run_id": "b", "x": 3, "code": code})
    assert st.entries()["b"]["x"] == 3
    assert st.entries()["a"]["x"] == 1
    assert _raw_ids(tmp_path) == ["a", "b"]


def test_a_store_computed_by_other_code_is_rerun(tmp_path, make_tiny):
    # Rewrite every result and index line as if another engine version had computed
    # them (its code key recorded): the sweep sees nothing finished, reruns every point,
    # replaces the result files and indexes current lines; the stale lines stay as history.
    from flockenv.provenance import code_key

    spec = sweep_from_dict(make_tiny(tmp_path / "s"))
    assert run_sweep(spec, workers=0, progress=False).ran == 4
    st = Store(spec.store)
    good = {p.run_id: load_result(st.result_path(p.run_id)) for p in spec.points}
    foreign = "0" * 24
    for p in spec.points:
        data = dict(np.load(st.result_path(p.run_id)))
        meta = json.loads(str(data["meta"]))
        data["meta"] = np.array(json.dumps({**meta, "code": foreign}))
        data["s"] = data["s"] * 0  # what other code computed: not what this code gives
        np.savez(st.result_path(p.run_id), **data)
    lines = [json.loads(x) for x in st.index_path.read_text().splitlines()]
    st.index_path.write_text("".join(json.dumps({**e, "code": foreign}) + "\n" for e in lines))
    assert st.entries() == {} and len(st.stale_entries()) == 4
    assert not any(st.is_finished(p.run_id, json.dumps(None)) for p in spec.points)
    r = run_sweep(spec, workers=0, progress=False)
    assert (r.ran, r.skipped, r.reindexed) == (4, 0, 0)
    assert set(st.entries()) == {p.run_id for p in spec.points} and st.stale_entries() == {}
    for p in spec.points:
        res = load_result(st.result_path(p.run_id))
        assert res["meta"]["code"] == code_key("simulate")
        np.testing.assert_array_equal(res["s"], good[p.run_id]["s"])
    assert len(_raw_ids(spec.store)) == 8  # 4 stale lines kept, 4 current appended


def test_sweep_is_idempotent(tmp_path, make_tiny):
    spec = sweep_from_dict(make_tiny(tmp_path / "s"))
    r1 = run_sweep(spec, workers=0, progress=False)
    assert (r1.ran, r1.skipped, r1.ok) == (4, 0, True)
    mtimes = {p.run_id: os.stat(p.run.output).st_mtime_ns for p in spec.points}
    lines = Path(spec.store, "index.jsonl").read_text()
    r2 = run_sweep(spec, workers=0, progress=False)
    assert (r2.ran, r2.skipped) == (0, 4)
    assert Path(spec.store, "index.jsonl").read_text() == lines
    assert mtimes == {p.run_id: os.stat(p.run.output).st_mtime_ns for p in spec.points}
    # Each entry carries the grid values and the summary the tables need.
    e = Store(spec.store).entries()[spec.points[0].run_id]
    assert e["params"]["L"] == 3 and e["N"] == 27 and e["summary"]["N"] == 27
    assert Path(spec.store, "logs", f"{spec.points[0].run_id}.log").read_text().count("done") == 1
    # Losing the index loses nothing: it is rebuilt from the self-describing files.
    Path(spec.store, "index.jsonl").unlink()
    assert Store(spec.store).rebuild_index() == 4
    assert run_sweep(spec, workers=0, progress=False).ran == 0


def test_interrupted_run_resumes_from_checkpoint_to_identical_result(
    tmp_path, make_tiny, monkeypatch
):
    data = make_tiny(tmp_path / "ref", seeds=(0,), steps=1000)
    ref = sweep_from_dict(data)
    run_sweep(ref, workers=0, progress=False)

    class Countdown(simulate_mod._StopFlag):
        # Acts like a SIGINT arriving after a few samples: simulate checkpoints and raises.
        reads = 0

        @property
        def hit(self):
            Countdown.reads += 1
            return Countdown.reads > 8

        @hit.setter
        def hit(self, value):
            pass

    data["store"] = str(tmp_path / "int")
    spec = sweep_from_dict(data)
    monkeypatch.setattr(simulate_mod, "_StopFlag", Countdown)
    r1 = run_sweep(spec, workers=0, progress=False)
    assert len(r1.failed) == 2 and r1.ran == 0
    assert all(Store(spec.store).has_checkpoint(p.run_id) for p in spec.points)
    assert Store(spec.store).entries() == {}
    monkeypatch.undo()
    r2 = run_sweep(spec, workers=0, progress=False)
    assert r2.ran == 2 and r2.ok
    assert not any(Store(spec.store).has_checkpoint(p.run_id) for p in spec.points)
    log = Store(spec.store).log_path(spec.points[0].run_id).read_text()
    assert "resuming from checkpoint" in log
    _assert_same_results(ref.store, spec.store, [p.run_id for p in spec.points])


def test_local_pool_with_two_workers_matches_in_process(tmp_path, make_tiny):
    a = sweep_from_dict(make_tiny(tmp_path / "a"))
    b = sweep_from_dict(make_tiny(tmp_path / "b"))
    run_sweep(a, workers=0, progress=False)
    rep = run_sweep(b, workers=2, progress=False)
    assert rep.ran == 4 and rep.ok
    _assert_same_results(a.store, b.store, [p.run_id for p in a.points])


def test_sweep_killed_with_sigkill_and_rerun_records_every_run_once(tmp_path, make_tiny):
    # Runs of ~0.6 s each on one numba thread, checkpointed often, so the kill lands mid-run.
    data = make_tiny(tmp_path / "killed", L=(5,), seeds=(0, 1), steps=60000, checkpoint_every=500)
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(data))
    spec = sweep_from_dict(data)
    proc = subprocess.Popen(
        [sys.executable, "-m", "flockenv.sweep", str(cfg), "--workers", "1", "--quiet"],
        start_new_session=True,  # its own process group: the kill takes the pool worker too
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    index = Path(spec.store, "index.jsonl")
    results = Path(spec.store, "results")

    def mid_sweep():
        # A run is indexed and a later one has checkpointed: the kill lands mid-run, on
        # a fast machine too (a fixed sleep after the first line let the sweep finish).
        done = index.exists() and index.read_text().strip()
        return bool(done) and results.is_dir() and any(results.glob("*.ckpt.npz"))

    deadline = time.time() + 60
    while time.time() < deadline and not mid_sweep():
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = set(Store(spec.store).entries())
    assert 1 <= len(done_before) < len(spec.points), "the kill must land mid-sweep"
    report = run_sweep(spec, workers=0, progress=False)
    assert report.ok
    ids = _raw_ids(spec.store)
    assert sorted(ids) == sorted(p.run_id for p in spec.points)  # each exactly once
    assert report.skipped == len(done_before)
    ref = sweep_from_dict({**data, "store": str(tmp_path / "ref")})
    run_sweep(ref, workers=0, progress=False)
    _assert_same_results(ref.store, spec.store, [p.run_id for p in spec.points])
    leftovers = [p for p in Path(spec.store, "results").iterdir() if "ckpt" in p.name]
    assert leftovers == []


def _children(pid):
    """PIDs of the live processes whose parent is ``pid`` (from /proc)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            fields = (d / "stat").read_text().rsplit(") ", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
        if fields[0] != "Z" and int(fields[1]) == pid:
            out.append(int(d.name))
    return out


def _alive(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc to find the workers")
def test_sigkill_of_the_driver_alone_takes_its_worker_and_the_rerun_matches(tmp_path, make_tiny):
    # The driver alone is killed (not its process group): its pool worker must not
    # survive it, computing and writing the run's checkpoint beside the rerun.
    # Runs long enough (~0.6 s each on one numba thread) that the kill, 0.3 s after the
    # first one finished, lands mid-sweep.
    data = make_tiny(tmp_path / "killed", L=(5,), seeds=(0, 1), steps=60000, checkpoint_every=500)
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(data))
    spec = sweep_from_dict(data)
    proc = subprocess.Popen(
        [sys.executable, "-m", "flockenv.sweep", str(cfg), "--workers", "1", "--quiet"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    index = Path(spec.store, "index.jsonl")
    deadline = time.time() + 60
    while time.time() < deadline and not (index.exists() and index.read_text().strip()):
        time.sleep(0.05)
    time.sleep(0.3)
    workers = _children(proc.pid)
    assert workers, "the driver should have a pool worker"
    proc.kill()
    proc.wait()
    deadline = time.time() + 5
    while time.time() < deadline and any(_alive(p) for p in workers):
        time.sleep(0.05)
    assert not [p for p in workers if _alive(p)], "a worker outlived its killed driver"
    done_before = set(Store(spec.store).entries())
    assert 1 <= len(done_before) < len(spec.points), "the kill must land mid-sweep"
    report = run_sweep(spec, workers=1, progress=False)
    assert report.ok and report.skipped == len(done_before)
    assert sorted(_raw_ids(spec.store)) == sorted(p.run_id for p in spec.points)
    ref = sweep_from_dict({**data, "store": str(tmp_path / "ref")})
    run_sweep(ref, workers=0, progress=False)
    _assert_same_results(ref.store, spec.store, [p.run_id for p in spec.points])


def test_finished_but_unindexed_result_is_indexed_without_recomputing(tmp_path, make_tiny):
    spec = sweep_from_dict(make_tiny(tmp_path / "s", seeds=(0,)))
    run_sweep(spec, workers=0, progress=False)
    mt = {p.run_id: os.stat(p.run.output).st_mtime_ns for p in spec.points}
    Path(spec.store, "index.jsonl").unlink()  # as if killed between result and index line
    rep = run_sweep(spec, workers=0, progress=False)
    assert (rep.reindexed, rep.ran) == (2, 0)
    assert mt == {p.run_id: os.stat(p.run.output).st_mtime_ns for p in spec.points}
    assert len(_raw_ids(spec.store)) == 2


def test_failed_run_is_reported_logged_and_not_indexed(tmp_path, make_tiny):
    data = make_tiny(tmp_path / "s", seeds=(0,))
    data["base"]["sim"]["max_speed_factor"] = 1.0001  # any fluctuation above v0 aborts
    spec = sweep_from_dict(data)
    rep = run_sweep(spec, workers=0, progress=False)
    assert not rep.ok and len(rep.failed) >= 1
    rid = next(iter(rep.failed))
    assert rid not in Store(spec.store).entries()
    assert "FAILED" in Store(spec.store).log_path(rid).read_text()


def test_ray_backend_matches_local(tmp_path, make_tiny):
    ray = pytest.importorskip("ray")
    a = sweep_from_dict(make_tiny(tmp_path / "local"))
    b = sweep_from_dict(make_tiny(tmp_path / "ray"))
    run_sweep(a, workers=0, progress=False)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        rep = run_sweep(b, backend="ray", progress=False)
        assert rep.ran == 4 and rep.ok
        assert run_sweep(b, backend="ray", progress=False).skipped == 4
    finally:
        ray.shutdown()
    _assert_same_results(a.store, b.store, [p.run_id for p in a.points])
    assert len(_raw_ids(b.store)) == 4


def test_cli_dry_run_and_exit_codes(tmp_path, make_tiny, capsys):
    from flockenv.sweep.cli import main

    cfg = tmp_path / "s.yaml"
    cfg.write_text(yaml.safe_dump(make_tiny(tmp_path / "store", seeds=(0,))))
    assert main([str(cfg), "--dry-run"]) == 0
    assert capsys.readouterr().out.count("todo") == 2
    assert main([str(cfg), "--workers", "0", "--quiet"]) == 0
    assert main([str(cfg), "--dry-run"]) == 0
    assert "2 points, 2 done" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("grid: {nope: [1]}\n")
    assert main([str(bad)]) == 2
