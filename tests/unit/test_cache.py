"""Caches keyed by the code that computed them, and ``flockenv cache``."""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flockenv import cache as C
from flockenv.provenance import CODE_SCOPES, code_key, module_sources, source_digest
from flockenv.sim import SimConfig

ROOT = Path(__file__).resolve().parents[2]


def _cfg():
    return SimConfig(L=3, T=0.01, control="marginal", lam=1.0, dt=0.01)


def test_the_test_session_has_its_own_cache():
    # conftest points FLOCKENV_CACHE at a fresh folder: nothing of the user's is read.
    root = Path(os.environ["FLOCKENV_CACHE"])
    assert C.cache_root() == root
    assert root != Path.home() / ".cache" / "flockenv"
    assert C.snapshot_dir() == root / "snapshots"


def test_cache_root_follows_xdg_without_flockenv_cache(monkeypatch, tmp_path):
    monkeypatch.delenv("FLOCKENV_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert C.cache_root() == tmp_path / "flockenv"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert C.cache_root() == Path.home() / ".cache" / "flockenv"


def test_code_key_scopes_cover_the_engine():
    files = {p.relative_to(ROOT).as_posix() for p in module_sources(CODE_SCOPES["snapshot"])}
    for name in ("flockenv/sim/rng.py", "flockenv/sim/integrate.py", "flockenv/env/snapshots.py"):
        assert name in files
    assert "flockenv/cli.py" not in files and "README.md" not in files
    with pytest.raises(KeyError, match="unknown scope"):
        code_key("nope")


def test_an_edit_to_the_noise_changes_the_code_key(tmp_path):
    # A copy of the engine's sources, then one edit to the noise generator: the digest of
    # the copy equals the real one before the edit (paths are relative), differs after.
    copy = tmp_path / "flockenv"
    shutil.copytree(ROOT / "flockenv" / "sim", copy / "sim")
    real = source_digest(module_sources(["flockenv.sim"]))
    assert source_digest(sorted(copy.rglob("*.py")), root=tmp_path) == real
    rng = copy / "sim" / "rng.py"
    rng.write_text(rng.read_text().replace("def ", "def  ", 1))
    assert source_digest(sorted(copy.rglob("*.py")), root=tmp_path) != real


def test_a_snapshot_written_by_other_code_is_recomputed(tmp_path):
    from flockenv.env import snapshots as S

    cfg = _cfg()
    want = S.thermalised_state(cfg, 30, 5, tmp_path, use_cache=False)
    key = S.snapshot_key(cfg, 30, 5)
    path = tmp_path / f"{key}.npz"
    # A foreign file under the present key's name (copied from a machine with other
    # code, say): same arrays layout, other code recorded, wrong state.
    bogus = {**want.to_arrays(), "vel": np.zeros_like(want.vel)}
    meta = {**S.snapshot_identity(cfg, 30, 5, code="0" * 24), "key": key}
    np.savez(path, **bogus, meta=np.array(json.dumps(meta)))
    got = S.thermalised_state(cfg, 30, 5, tmp_path)
    np.testing.assert_array_equal(got.vel, want.vel)
    assert C.snapshot_is_current(path)  # rewritten by the present code
    # A file of the old format (no meta) is not served either.
    np.savez(path, **bogus)
    assert not C.snapshot_is_current(path)
    np.testing.assert_array_equal(S.thermalised_state(cfg, 30, 5, tmp_path).vel, want.vel)


def test_other_code_files_its_snapshots_under_another_key():
    from flockenv.env import snapshots as S

    cfg = _cfg()
    assert S.snapshot_key(cfg, 30, 5) == S.snapshot_key(cfg, 30, 5, code=code_key("snapshot"))
    assert S.snapshot_key(cfg, 30, 5) != S.snapshot_key(cfg, 30, 5, code="0" * 24)


def test_cache_listing_and_clearing(tmp_path, monkeypatch, capsys):
    from flockenv.env import snapshots as S

    monkeypatch.setenv("FLOCKENV_CACHE", str(tmp_path))
    S.thermalised_state(_cfg(), 20, 1)
    S.thermalised_state(_cfg(), 20, 2)
    stale = C.snapshot_dir() / ("f" * 24 + ".npz")
    np.savez(stale, pos=np.zeros((1, 3)))
    snaps = C.list_snapshots()
    assert len(snaps.files) == 3 and snaps.stale == [stale] and snaps.size > 0
    # A file of the old layout ($FLOCKENV_CACHE itself held snapshots) is listed stale.
    legacy = tmp_path / ("e" * 24 + ".npz")
    np.savez(legacy, pos=np.zeros((1, 3)))
    assert C.list_snapshots().stale == [stale, legacy]
    legacy.unlink()
    assert C.main([]) == 0
    out = capsys.readouterr().out
    assert "snapshots" in out and "3 entries" in out and "1 stale" in out
    assert C.main(["--json", "--only", "snapshots"]) == 0
    (row,) = json.loads(capsys.readouterr().out)
    assert (row["entries"], row["stale"]) == (3, 1)
    assert C.main(["clear", "--stale", "--only", "snapshots"]) == 0
    assert "removed 1 stale" in capsys.readouterr().out
    assert len(C.list_snapshots().files) == 2 and not stale.exists()
    assert C.main(["clear", "--only", "snapshots"]) == 0
    assert C.list_snapshots().files == []


def test_kernel_cache_is_listed_current_after_import():
    from flockenv._jit_cache import kernel_cache_files

    for _, (files, current) in kernel_cache_files().items():
        assert current
        assert all(f.suffix in (".nbi", ".nbc") for f in files)


def test_flockenv_cache_command(tmp_path):
    env = {**os.environ, "FLOCKENV_CACHE": str(tmp_path)}
    out = subprocess.run(
        [sys.executable, "-m", "flockenv", "cache"],
        capture_output=True,
        text=True,
        env=env,
        cwd=ROOT,
        check=True,
    ).stdout
    assert "snapshots" in out and str(tmp_path / "snapshots") in out and "kernels" in out
