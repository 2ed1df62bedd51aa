"""The base layer's file helpers: atomic writes, strict JSON, provenance."""

import json
import math
import os

import numpy as np
import pytest

from flockenv.io import json_safe, remove_stale_temps, savez_atomic, write_atomic
from flockenv.provenance import __version__, code_id, code_version


def test_write_atomic_replaces_the_file_whole_and_leaves_no_temporary(tmp_path):
    path = tmp_path / "sub" / "out.json"
    write_atomic(path, "old")
    write_atomic(path, b"new bytes")
    assert path.read_bytes() == b"new bytes"
    assert sorted(p.name for p in path.parent.iterdir()) == ["out.json"]


def test_written_files_get_the_umask_mode_not_0600(tmp_path):
    mask = os.umask(0o022)
    try:
        a = write_atomic(tmp_path / "a.txt", "x")
        b = savez_atomic(tmp_path / "b.npz", {"v": np.arange(3)})
    finally:
        os.umask(mask)
    assert oct(a.stat().st_mode & 0o777) == oct(0o644)
    assert oct(b.stat().st_mode & 0o777) == oct(0o644)


def test_savez_atomic_round_trips_and_cleans_up_on_failure(tmp_path, monkeypatch):
    path = savez_atomic(tmp_path / "s.npz", {"pos": np.eye(3)})
    with np.load(path) as data:
        np.testing.assert_array_equal(data["pos"], np.eye(3))

    def disk_full(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", disk_full)
    with pytest.raises(OSError, match="disk full"):
        savez_atomic(tmp_path / "s.npz", {"pos": np.zeros(3)})
    with np.load(path) as data:  # the old file is intact
        np.testing.assert_array_equal(data["pos"], np.eye(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.npz"]


def test_remove_stale_temps_deletes_only_a_killed_writers_temporaries(tmp_path):
    path = write_atomic(tmp_path / "run.ckpt.npz", b"x")
    # What _temp_beside names a temporary, as a kill -9 between create and rename leaves it.
    stale = [tmp_path / ".run.ckpt.npz.4242.deadbeef.tmp.npz", tmp_path / ".run.ckpt.npz.7.ab.tmp"]
    keep = [tmp_path / ".other.npz.4242.deadbeef.tmp.npz", tmp_path / "run.npz"]
    for p in stale + keep:
        p.write_bytes(b"")
    assert remove_stale_temps(path) == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [path.name] + [p.name for p in keep]
    )
    assert remove_stale_temps(path) == 0


class _Size:
    box = (8, 4, 4)


def test_json_safe_gives_strict_json():
    doc = {
        1: np.float64(0.5),
        "nan": math.nan,
        "inf": np.float32(np.inf),
        "arr": np.array([1.0, np.nan]),
        "flag": np.bool_(True),
        "count": np.int64(3),
        "size": _Size(),
        "nested": ({"x": (1, 2)},),
    }
    out = json.loads(json.dumps(json_safe(doc), allow_nan=False))
    assert out == {
        "1": 0.5,
        "nan": None,
        "inf": None,
        "arr": [1.0, None],
        "flag": True,
        "count": 3,
        "size": [8, 4, 4],
        "nested": [{"x": [1, 2]}],
    }
    assert type(json_safe(np.bool_(False))) is bool
    assert json_safe(np.array([np.longdouble(0.25), np.longdouble("inf")])) == [0.25, None]
    assert json_safe(np.arange(4).reshape(2, 2)) == [[0, 1], [2, 3]]


def test_code_version_names_the_package_and_code_id_prefers_the_commit():
    v = code_version()
    assert v["flockenv"] == __version__
    assert code_id() == v.get("git", __version__)
