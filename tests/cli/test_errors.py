"""Bugs 2-4: every command fails with one line ``flockenv <command>: ...`` and exit code 2."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

import flockenv.io
import flockenv.simulate
from flockenv.cli import main, user_error_message

ROOT = Path(__file__).resolve().parents[2]


def run_cli(capsys, argv):
    rc = main(argv)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def assert_one_line_error(err, command, *needles):
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"flockenv {command}: "), err
    assert "Traceback" not in err
    for n in needles:
        assert n in lines[0], err


@pytest.fixture
def tiny_run(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_text(
        yaml.safe_dump(
            {
                "sim": {"L": 4, "T": 0.01},
                "run": {"steps": 100, "thermalize": 0, "sample_every": 50, "corr_every": 50},
            }
        )
    )
    return p


@pytest.fixture
def bad_yaml(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("sim: [1\n  x: :\n")
    return p


@pytest.fixture
def no_compute(monkeypatch):
    """Fail the test if a simulation is started (errors must come before any step)."""

    def boom(*a, **k):
        raise AssertionError("a simulation was started")

    monkeypatch.setattr(flockenv.simulate, "Simulation", boom)


# ---------------------------------------------------------------- bug 4: simulate input
@pytest.mark.parametrize(
    "override,field",
    [("L=abc", "L="), ("L=[4,4]", "L="), ("box=[a,b,c]", "box="), ("n_c=abc", "n_c=")],
)
def test_bad_sim_values_are_one_line_errors(capsys, no_compute, override, field):
    rc, out, err = run_cli(capsys, ["simulate", override])
    assert rc == 2
    assert_one_line_error(err, "simulate", "configuration error", field)


def test_section_that_is_not_a_mapping(capsys, tmp_path, no_compute):
    p = tmp_path / "s.yaml"
    p.write_text("sim: 5\n")
    rc, _, err = run_cli(capsys, ["simulate", str(p)])
    assert rc == 2
    assert_one_line_error(err, "simulate", str(p), "'sim'", "mapping")


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "{missing}"],
        ["train", "{missing}"],
        ["experiment", "{missing}"],
    ],
)
def test_missing_config_file(capsys, tmp_path, argv):
    missing = tmp_path / "nope.yaml"
    argv = [a.format(missing=missing) for a in argv]
    rc, _, err = run_cli(capsys, argv)
    assert rc == 2
    assert_one_line_error(err, argv[0], str(missing))


@pytest.mark.parametrize(
    "argv",
    [
        ["simulate", "{bad}"],
        ["sweep", "{bad}"],
        ["reproduce", "fig3", "--config", "{bad}"],
        ["evaluate", "{bad}"],
        ["train", "{bad}"],
        ["search-law", "{bad}"],
        ["analyze", "baseline:linear:g=0.01", "--config", "{bad}"],
        ["experiment", "{bad}"],
    ],
)
def test_malformed_yaml_every_command(capsys, bad_yaml, argv):
    argv = [a.format(bad=bad_yaml) for a in argv]
    rc, _, err = run_cli(capsys, argv)
    assert rc == 2
    assert_one_line_error(err, argv[0], str(bad_yaml), "malformed YAML", "line 2")


def test_malformed_override(capsys, no_compute):
    rc, _, err = run_cli(capsys, ["simulate", "L=[4,4"])
    assert rc == 2
    assert_one_line_error(err, "simulate", "override", "malformed YAML")


def test_missing_init_file(capsys, tmp_path, no_compute):
    missing = tmp_path / "snap.npz"
    rc, _, err = run_cli(capsys, ["simulate", "L=4", "init=snapshot", f"init_file={missing}"])
    assert rc == 2
    assert_one_line_error(err, "simulate", "init_file", str(missing))


# ------------------------------------------------- bug 3: outputs checked before computing
def test_out_naming_an_existing_folder(capsys, tmp_path, tiny_run, no_compute):
    folder = tmp_path / "res.npz"
    folder.mkdir()
    rc, _, err = run_cli(capsys, ["simulate", str(tiny_run), "--out", str(folder)])
    assert rc == 2
    assert_one_line_error(err, "simulate", "run.output", str(folder), "folder")


def test_out_below_a_file(capsys, tmp_path, tiny_run, no_compute):
    f = tmp_path / "afile"
    f.write_text("x")
    rc, _, err = run_cli(capsys, ["simulate", str(tiny_run), "--out", str(f / "r.npz")])
    assert rc == 2
    assert_one_line_error(err, "simulate", "run.output", str(f), "not a folder")


def test_unwritable_output_folder_found_before_any_step(
    capsys, tmp_path, tiny_run, monkeypatch, no_compute
):
    ro = tmp_path / "ro"
    ro.mkdir()
    real = os.access
    # os.access is the check (root passes chmod 555, so the test fakes the answer).
    monkeypatch.setattr(
        flockenv.io.os, "access", lambda p, m: False if Path(p) == ro else real(p, m)
    )
    out = ro / "sub" / "r.npz"
    rc, _, err = run_cli(capsys, ["simulate", str(tiny_run), "--out", str(out)])
    assert rc == 2
    assert_one_line_error(err, "simulate", "run.output", str(ro), "not writable")
    assert not (ro / "sub").exists()


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_output_folder_for_real(capsys, tmp_path, tiny_run, no_compute):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        rc, _, err = run_cli(capsys, ["simulate", str(tiny_run), "--out", str(ro / "r.npz")])
    finally:
        ro.chmod(0o755)
    assert rc == 2
    assert_one_line_error(err, "simulate", "not writable")


def test_check_helpers(tmp_path):
    from flockenv.config import ConfigError
    from flockenv.io import check_readable_file, check_writable_dir, check_writable_file

    f = tmp_path / "f.txt"
    f.write_text("x")
    assert check_writable_file(tmp_path / "a" / "b" / "c.npz", "x") == tmp_path / "a/b/c.npz"
    assert check_writable_file(f, "x") == f  # replacing an existing file is fine
    assert check_writable_dir(tmp_path / "new" / "dir", "x") == tmp_path / "new/dir"
    assert check_writable_dir(tmp_path, "x") == tmp_path
    assert check_readable_file(f, "x") == f
    with pytest.raises(ConfigError, match="the report: .* is a folder"):
        check_writable_file(tmp_path, "the report")
    with pytest.raises(ConfigError, match="figures: .* is a file"):
        check_writable_dir(f, "figures")
    with pytest.raises(ConfigError, match="not a folder"):
        check_writable_dir(f / "sub", "figures")
    with pytest.raises(ConfigError, match="snapshot: .* does not exist"):
        check_readable_file(tmp_path / "none.npz", "snapshot")
    assert not (tmp_path / "a").exists() and not (tmp_path / "new").exists()


def test_reproduce_no_run_on_empty_store(capsys, tmp_path):
    store = tmp_path / "store"
    rc, _, err = run_cli(
        capsys, ["reproduce", "fig3", "--store", str(store), "--no-run", "--quiet"]
    )
    assert rc == 2
    assert_one_line_error(err, "reproduce", str(store), "drop --no-run")


def test_reproduce_out_that_is_a_file_is_refused_before_the_sweep(capsys, tmp_path):
    f = tmp_path / "afile"
    f.write_text("x")
    rc, out, err = run_cli(
        capsys, ["reproduce", "fig3", "--store", str(tmp_path / "s"), "--out", str(f)]
    )
    assert rc == 2
    assert_one_line_error(err, "reproduce", "--out", str(f))
    assert not (tmp_path / "s").exists() and "sweep:" not in out


# ------------------------------------------------------------ bug 2: the top-level handler
def test_debug_flag_and_env_show_the_traceback(capsys, tmp_path, monkeypatch, no_compute):
    monkeypatch.delenv("FLOCKENV_DEBUG", raising=False)
    rc, _, err = run_cli(capsys, ["--debug", "simulate", str(tmp_path / "nope.yaml")])
    assert rc == 2 and "Traceback" in err and "FileNotFoundError" in err
    assert err.rstrip().splitlines()[-1].startswith("flockenv simulate: ")
    monkeypatch.setenv("FLOCKENV_DEBUG", "1")
    rc, _, err = run_cli(capsys, ["simulate", "L=abc"])
    assert rc == 2 and "Traceback" in err and "ConfigError" in err
    monkeypatch.setenv("FLOCKENV_DEBUG", "0")
    rc, _, err = run_cli(capsys, ["simulate", "L=abc"])
    assert rc == 2 and "Traceback" not in err


def test_a_bug_is_not_hidden(monkeypatch):
    def broken(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(flockenv.simulate, "load_run_configs", broken)
    with pytest.raises(ZeroDivisionError):
        main(["simulate"])


@pytest.mark.parametrize("command", ["sweep", "evaluate", "search-law"])
def test_commands_that_report_their_own_errors_still_do(capsys, tmp_path, command):
    # These catch OSError themselves and print "configuration error: ..." (kept).
    missing = tmp_path / "nope.yaml"
    rc, _, err = run_cli(capsys, [command, str(missing)])
    assert rc == 2
    assert_one_line_error(err, command, "configuration error", str(missing))


def test_missing_training_extra_names_it(capsys, monkeypatch, tmp_path):
    # A core-only install: torch / SB3 / cma are not importable.
    for mod in ("torch", "stable_baselines3", "cma"):
        monkeypatch.setitem(sys.modules, mod, None)
    rc, _, err = run_cli(
        capsys,
        ["train", str(ROOT / "configs" / "train" / "smoke.yaml"), "--out", str(tmp_path / "t")],
    )
    assert rc == 2
    assert_one_line_error(err, "train", "pip install 'flockenv[train]'")


@pytest.mark.parametrize(
    "name,extra", [("torch", "train"), ("cma", "train"), ("ray", "distributed")]
)
def test_import_error_messages(name, extra):
    msg = user_error_message(ModuleNotFoundError(f"No module named '{name}'", name=name))
    assert f"pip install 'flockenv[{extra}]'" in msg and repr(name) in msg
    assert user_error_message(ModuleNotFoundError("x", name="flockenv.nothing")) is None


def test_real_process_prints_one_line_and_exits_2(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "flockenv", "simulate", str(tmp_path / "nope.yaml")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(ROOT), "FLOCKENV_DEBUG": ""},
        timeout=120,
    )
    assert r.returncode == 2, r.stderr
    assert_one_line_error(r.stderr, "simulate", "nope.yaml", "No such file")


def test_snapshot_init_file_that_exists_still_runs(capsys, tmp_path, monkeypatch):
    # The init_file check must not refuse a valid snapshot.
    monkeypatch.chdir(tmp_path)
    snap = tmp_path / "snap.npz"
    rng = np.random.default_rng(0)
    pos = rng.random((64, 3)) * 4
    vel = rng.normal(size=(64, 3))
    vel *= 0.1 / np.linalg.norm(vel, axis=1, keepdims=True)
    np.savez(snap, pos=pos, vel=vel, box=np.array([4.0, 4.0, 4.0]))
    rc, out, err = run_cli(
        capsys,
        [
            "simulate",
            "L=4",
            "init=snapshot",
            f"init_file={snap}",
            "run.steps=100",
            "run.thermalize=0",
            "--quiet",
        ],
    )
    assert rc == 0, err
    assert out.startswith("wrote runs/")


def test_a_foreign_package_with_a_generic_name_stops_the_command(tmp_path, monkeypatch, capsys):
    # OpenAI's `baselines` (or PyPI's `agents`) found first on sys.path must not run.
    import sys

    foreign = tmp_path / "baselines"
    foreign.mkdir()
    (foreign / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [m for m in sys.modules if m == "baselines" or m.startswith("baselines.")]:
        monkeypatch.delitem(sys.modules, name)
    from flockenv.cli import main

    assert main(["evaluate", "--help"]) == 2
    err = capsys.readouterr().err
    assert "'baselines'" in err and str(foreign) in err and "virtual environment" in err


def test_the_project_packages_carry_the_marker():
    from flockenv.cli import check_own_package

    check_own_package("baselines")
    check_own_package("agents")
