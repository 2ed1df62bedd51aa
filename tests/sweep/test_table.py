"""``flockenv sweep CONFIG --table``, ``load_index`` and ``to_dataframe``."""

import builtins
import os
import sys
from pathlib import Path

import pytest
import yaml

from flockenv.sweep import Store, load_index, run_sweep, sweep_from_dict, to_dataframe
from flockenv.sweep.cli import main


@pytest.fixture
def half_done(tmp_path, make_tiny):
    """A 4-point tiny sweep with 2 points run (its YAML, spec and the half that ran)."""
    data = make_tiny(tmp_path / "store")
    cfg = tmp_path / "sweep.yaml"
    cfg.write_text(yaml.safe_dump(data))
    full = sweep_from_dict(data)
    half = sweep_from_dict({**data, "grid": {**data["grid"], "seed": [0]}})
    assert run_sweep(half, workers=0, progress=False).ok
    return cfg, full, half


def test_load_index_gives_flat_rows_for_a_store_or_a_config(half_done):
    cfg, full, half = half_done
    by_store = load_index(full.store)
    by_cfg = load_index(cfg)
    assert len(by_store) == len(by_cfg) == 2
    entries = Store(full.store).entries()
    for row in by_cfg:
        e = entries[row["run_id"]]
        assert row["seed"] == 0 and row["L"] == 3 and row["control"] in ("linear", "marginal")
        assert row["N"] == 27 and row["wall_s"] == e["wall_s"] and row["path"] == e["path"]
        for k, v in e["summary"].items():  # summary keys flattened (N is the entry's N)
            assert row[k] == v
        assert "summary.N" not in row and not any(isinstance(v, dict) for v in row.values())
    assert [r["run_id"] for r in by_cfg] == [p.run_id for p in full.points if p.run_id in entries]
    assert load_index(Store(full.store)) == by_store == load_index(full.store / "index.jsonl")
    assert load_index(full) == by_cfg
    with pytest.raises(FileNotFoundError):
        load_index(full.store / "nope")


def test_load_index_of_a_config_fills_grid_values_of_rebuilt_entries(tmp_path, make_tiny):
    data = make_tiny(tmp_path / "s", seeds=(0,))
    spec = sweep_from_dict(data)
    run_sweep(spec, workers=0, progress=False)
    Path(spec.store, "index.jsonl").unlink()
    Store(spec.store).rebuild_index()  # entries from the files alone: params = {}
    assert "seed" not in load_index(spec.store)[0]
    assert {r["seed"] for r in load_index(spec)} == {0}


def test_to_dataframe_names_pip_install_pandas_without_pandas(half_done, monkeypatch):
    _, full, _ = half_done
    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas" or name.startswith("pandas."):
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "pandas", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match="pip install pandas"):
        to_dataframe(full.store)


def test_to_dataframe_with_pandas(half_done):
    pd = pytest.importorskip("pandas")
    _, full, _ = half_done
    df = to_dataframe(full.store)
    assert isinstance(df, pd.DataFrame) and len(df) == 2
    assert {"run_id", "L", "seed", "N", "s_mean", "wall_s"} <= set(df.columns)


def test_cli_table_lists_every_point_and_the_counts_without_running(half_done, capsys):
    cfg, full, _ = half_done
    index = Path(full.store, "index.jsonl")
    before = (index.read_text(), sorted(os.listdir(Path(full.store, "results"))))
    assert main([str(cfg), "--table"]) == 0
    out = capsys.readouterr().out
    assert (index.read_text(), sorted(os.listdir(Path(full.store, "results")))) == before
    lines = out.strip().splitlines()
    header = lines[0].split()
    assert header[:2] == ["run_id", "status"]
    assert {"control", "L", "seed", "N", "s_mean", "xi_mean", "wall_s"} <= set(header)
    body = lines[1:-1]
    assert len(body) == len(full.points) == 4
    entries = Store(full.store).entries()
    for p in full.points:
        (line,) = [x for x in body if x.startswith(p.run_id)]
        assert line.split()[1] == ("done" if p.run_id in entries else "todo")
    assert lines[-1].startswith("sweep tiny: 4 points, 2 finished, 2 missing (0 with a checkpoint)")
