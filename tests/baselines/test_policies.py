"""Policies beside the built-in controllers: specs, the burn-in protocol, errors, saved policies."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from baselines import evaluate
from baselines.evaluate.config import load_config
from baselines.evaluate.run import batches, make_jobs, run_all
from baselines.policy_spec import (
    CheckedPolicy,
    PolicyError,
    is_factory,
    parse_policy,
    resolve_policy,
    spec_kind,
)
from flockenv.config import ConfigError
from tests.baselines import policy_helpers as helpers

ROOT = Path(__file__).resolve().parents[2]
QUICK = ROOT / "tests/configs/eval/quick.yaml"
HELPERS = "tests.baselines.policy_helpers"
LINEAR = f"{HELPERS}:linear"
#: The measured quantities of a run record (what must agree between two runs of one law).
MEASURED = [
    "steps",
    "episode_time",
    "therm_time",
    "reward",
    "corr_term",
    "drift_term",
    "drift_penalty",
    "s_over_v0",
    "s_std",
    "phi",
    "xi_over_L",
    "n_xi",
    "s_first_half",
    "s_second_half",
    "xi_first_half",
    "xi_second_half",
    "nn_mean_end",
    "terminated",
]


def tiny(tmp_path, *extra, policies=()):
    """quick.yaml on 3^3, two seeds, 40-step episodes; reference linear g = 1."""
    return load_config(
        QUICK,
        [
            f"output={tmp_path / 'out'}",
            f"cache_dir={tmp_path / 'cache'}",
            "controllers=[{name: linear, g: 1.0}, {name: zero}]",
            "reference=linear g=1",
            "sizes=[3]",
            "seeds=[2, 0]",
            "episode.min_steps=40",
            "episode.max_steps=40",
            *extra,
        ],
        policies=policies,
    )


def by_label(records, label):
    return sorted((r for r in records if r["label"] == label), key=lambda r: r["seed"])


# ------------------------------------------------------------------------ specs
def test_spec_kinds(tmp_path):
    run = tmp_path / "ppo_run"
    run.mkdir()
    (run / "model.zip").write_bytes(b"")
    law = tmp_path / "law.json"
    law.write_text("{}")
    assert spec_kind(str(run)) == "ppo" and spec_kind(str(run / "model.zip")) == "ppo"
    assert spec_kind(str(law)) == "law"
    assert spec_kind(LINEAR) == "callable"
    assert parse_policy(str(run)).label == "ppo ppo_run"
    assert parse_policy(str(run / "model.zip")).label == "ppo ppo_run"
    assert parse_policy(str(law)).label == "law law"
    assert parse_policy(LINEAR).label == LINEAR
    spec = parse_policy({"policy": LINEAR, "label": "mine", "env": {"features": []}})
    assert (spec.kind, spec.label, spec.env, spec.burn_in_time) == (
        "callable",
        "mine",
        {"features": []},
        None,
    )
    assert parse_policy(helpers.linear_v1).kind == "object"
    assert parse_policy(helpers.linear_v1).label == "linear_v1"


@pytest.mark.parametrize(
    "item,match",
    [
        ("nope", r"policies: policy 'nope': no such file, and not module:callable; give a PPO run"),
        ("runs/does/not/exist", "no such file"),
        (f"{HELPERS}:missing", r"has no 'missing'"),
        (f"{HELPERS}:NOT_CALLABLE", r"'NOT_CALLABLE' is a int, not callable"),
        ("no_such_module_xyz:f", r"cannot import module 'no_such_module_xyz'"),
        ({"policy": LINEAR, "lable": "x"}, r"keys must be"),
        ({"label": "x"}, r"keys must be"),
        ({"policy": LINEAR, "burn_in_time": -1}, r"burn_in_time=-1: must be a number >= 0"),
        ({"policy": LINEAR, "env": [1]}, r"env=\[1\]: must be a mapping"),
        (3, r"give a PPO run folder"),
    ],
)
def test_bad_specs_raise_one_line_config_errors(item, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_policy(item)
    assert "\n" not in str(info.value)


def test_a_folder_without_model_zip_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="a folder without model.zip is not a policy"):
        parse_policy(str(tmp_path))


def test_config_errors_name_the_entry(tmp_path):
    with pytest.raises(ConfigError, match=r"policies\[1\]: .*'nope'"):
        tiny(tmp_path, policies=[LINEAR, "nope"])
    with pytest.raises(ConfigError, match=r"labels \['linear g=1'\] appear twice"):
        tiny(tmp_path, policies=[{"policy": LINEAR, "label": "linear g=1"}])
    with pytest.raises(ConfigError, match=r"policies\[0\] \(.*\): env: .*a_max"):
        tiny(tmp_path, policies=[{"policy": LINEAR, "env": {"a_max": -1}}])
    with pytest.raises(ConfigError, match=r"reference='marginal': not one of the controllers"):
        tiny(tmp_path, "reference=marginal", policies=[LINEAR])
    with pytest.raises(ConfigError, match=r"thermalize.policy_time=-2"):
        tiny(tmp_path, "thermalize.policy_time=-2")


def test_factories_are_told_by_their_first_parameter():
    assert is_factory(helpers.linear) and is_factory(helpers.counting_linear)
    assert not is_factory(helpers.linear_v1) and not is_factory(helpers.wrong_shape)
    from baselines.controllers import LinearController

    assert not is_factory(LinearController(1.0))


# ---------------------------------------------------------------- output checks
def test_checked_policy_refuses_bad_outputs():
    obs = np.ones((27, 2))
    with pytest.raises(PolicyError, match=r"policy 'w' returned shape \(27, 2\) for 27 birds"):
        CheckedPolicy(helpers.wrong_shape, "w")(obs)
    with pytest.raises(PolicyError, match=r"policy 'n' returned a non-finite force for bird 3"):
        CheckedPolicy(helpers.nan_force, "n")(obs)
    with pytest.raises(PolicyError, match=r"returned shape \(\) for 27 birds"):
        CheckedPolicy(lambda o: 0.0, "s")(obs)
    with pytest.raises(PolicyError, match=r"returned dict, not an array"):
        CheckedPolicy(lambda o: {"a": 1}, "d")(obs)
    ok = CheckedPolicy(helpers.linear_v1, "ok")(obs)
    assert ok.shape == (27, 1) and ok.dtype == np.float64


@pytest.mark.parametrize(
    "spec,match",
    [
        (f"{HELPERS}:wrong_shape", r"returned shape \(27, 2\) for 27 birds; it must return"),
        (f"{HELPERS}:nan_force", r"returned a non-finite force for bird 3 \(nan\)"),
        (f"{HELPERS}:returns_none", r"the factory returned a NoneType, not a callable"),
    ],
)
def test_the_command_line_stops_a_bad_policy_with_one_line(tmp_path, capsys, spec, match):
    argv = [str(QUICK), "sizes=[3]", "seeds=[0]", f"cache_dir={tmp_path / 'c'}", "--quiet"]
    rc = evaluate.main([*argv, "--out", str(tmp_path / "o"), "--policy", spec])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert err.startswith("flockenv evaluate: policy error: policy ")
    assert re_search(match, err)
    assert not (tmp_path / "o" / "baselines.md").exists()  # stopped before any run


def test_the_command_line_names_an_unknown_spec(tmp_path, capsys):
    rc = evaluate.main([str(QUICK), "--quiet", "--policy", "runs/nope", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert "policies[0]: policy 'runs/nope': no such file, and not module:callable" in err


def re_search(pattern, text):
    import re

    return re.search(pattern, text) is not None


# ------------------------------------------------------------------ the protocol
def test_a_zero_burn_in_from_the_laws_own_warm_start_is_the_builtin_run_bitwise(tmp_path):
    # The reference is linear g = 1 and the policy is the same law: with no burn-in the
    # policy's run is the built-in's run (same snapshot, seed, law, env), so every
    # measured number agrees bit for bit; with a burn-in it starts elsewhere.
    cfg = tiny(tmp_path, "thermalize.policy_time=0", policies=[LINEAR])
    records = run_all(cfg, progress=False)
    builtin, policy = by_label(records, "linear g=1"), by_label(records, LINEAR)
    assert [r["burn_in_steps"] for r in policy] == [0, 0]
    for a, b in zip(builtin, policy, strict=True):
        assert {k: a[k] for k in MEASURED} == {k: b[k] for k in MEASURED}
    burned = tiny(
        tmp_path, "thermalize.policy_time=0.5", f"output={tmp_path / 'b'}", policies=[LINEAR]
    )
    after = by_label(run_all(burned, progress=False), LINEAR)
    assert [r["burn_in_steps"] for r in after] == [50, 50]
    assert all(a["reward"] != b["reward"] for a, b in zip(after, policy, strict=True))
    assert all(a["s_first_half"] != b["s_first_half"] for a, b in zip(after, policy, strict=True))


def test_the_burn_in_runs_under_the_policy_and_is_recorded(tmp_path):
    helpers.CALLS.clear()
    cfg = tiny(tmp_path, "thermalize.policy_time=0.3", policies=[f"{HELPERS}:counting_linear"])
    records = run_all(cfg, progress=False)
    mine = by_label(records, f"{HELPERS}:counting_linear")
    # One probe call, then per run 30 burn-in decisions and the 40 measured ones.
    assert len(helpers.CALLS) == 1 + 2 * (30 + 40) and set(helpers.CALLS) == {27}
    for r in mine:
        assert (r["burn_in_steps"], r["burn_in_time"], r["burn_in_target"]) == (30, 0.3, 0.3)
        assert r["kind"] == "callable" and r["spec"] == f"{HELPERS}:counting_linear"
        assert r["start"] == "linear g=1" and not r["burn_in_capped"]
        assert r["steps"] == 40 and r["substeps"] == 1 and not r["burn_in_terminated"]
    logged = [json.loads(x) for x in (tmp_path / "out" / "runs.jsonl").read_text().splitlines()]
    assert {r["label"] for r in logged if "burn_in_time" in r} == {f"{HELPERS}:counting_linear"}


def test_the_default_burn_in_is_the_longest_builtin_warm_start_and_is_capped(tmp_path):
    cfg = tiny(
        tmp_path, "thermalize.min_time=0.2", "thermalize.marginal_time=0.5", policies=[LINEAR]
    )
    job = next(j for j in make_jobs(cfg) if "policy" in j)
    assert job["burn_in_physics_steps"] == 50 and job["burn_in_target"] == 0.5
    # quick.yaml caps warm starts at 2e4 particle-steps: 740 steps at N = 27.
    capped = tiny(tmp_path, "thermalize.policy_time=10", policies=[LINEAR])
    job = next(j for j in make_jobs(capped) if "policy" in j)
    assert job["burn_in_physics_steps"] == 740 and job["burn_in_capped"]
    own = tiny(tmp_path, policies=[{"policy": LINEAR, "burn_in_time": 0.1}])
    assert next(j for j in make_jobs(own) if "policy" in j)["burn_in_physics_steps"] == 10


def test_a_policy_with_its_own_substeps_runs_the_same_times(tmp_path):
    spec = {"policy": LINEAR, "label": "held", "env": {"substeps": 2}}
    cfg = tiny(tmp_path, "thermalize.policy_time=0.2", "env.corr_every=10", policies=[spec])
    records = run_all(cfg, progress=False)
    held, builtin = by_label(records, "held"), by_label(records, "linear g=1")
    for h, b in zip(held, builtin, strict=True):
        assert (h["steps"], h["substeps"], h["burn_in_steps"]) == (20, 2, 10)
        assert h["episode_time"] == b["episode_time"] == pytest.approx(0.4)
        assert h["n_xi"] == b["n_xi"] == 4  # corr_every 10 -> 5: xi at the same times


# ------------------------------------------------------------------- reports
def test_the_report_has_the_leaderboard_with_the_policy(tmp_path, capsys):
    argv = [str(QUICK), "sizes=[3]", "seeds=[0, 1]", "episode.min_steps=30", "episode.max_steps=30"]
    argv += ["controllers=[{name: linear, g: 1.0}, {name: zero}]", "reference=linear g=1"]
    argv += [f"cache_dir={tmp_path / 'c'}", "thermalize.policy_time=0.1", "--quiet"]
    assert evaluate.main([*argv, "--out", str(tmp_path / "o"), "--policy", LINEAR]) == 0
    out = capsys.readouterr().out
    assert "## Leaderboard" in out and "| - linear g=1 | burn-in | unstable |" in out
    board = out[out.index("## Leaderboard") :].split("\n\n")[2].splitlines()
    row = next(line for line in board if LINEAR in line)
    assert "| callable |" in row and row.rstrip().endswith("| 0.1 |  |")
    ref_row = next(line for line in board if "| linear g=1 |" in line)
    assert ref_row.endswith("| (reference) |  |  |")
    assert "Policies (" in out and "burn in under themselves for 0.1 time units" in out
    runs = (tmp_path / "o" / "runs.csv").read_text().splitlines()
    header = runs[0].split(",")
    assert header[-1] == "wall_burn_in" and "burn_in_time" in header
    assert sum(LINEAR in line for line in runs) == 2
    table = (tmp_path / "o" / "baselines.csv").read_text()
    assert LINEAR in table and "burn_in_time" in table.splitlines()[0]


# --------------------------------------------------------------- saved policies
def test_a_law_file_is_scored_through_the_agents_loader(tmp_path):
    from agents.laws import PolynomialLaw, save_law

    lam = 0.1
    path = save_law(PolynomialLaw([0.0, 0.0, 8 * lam]), tmp_path / "marg.json")  # marginal
    cfg = tiny(
        tmp_path,
        "controllers=[{name: marginal, lam: 0.1}]",
        "reference=marginal",
        "thermalize.policy_time=0",
        policies=[str(path)],
    )
    records = run_all(cfg, progress=False)
    law, builtin = by_label(records, "law marg"), by_label(records, "marginal lam=0.1")
    assert [r["kind"] for r in law] == ["law", "law"]
    for a, b in zip(law, builtin, strict=True):
        # The same law (Horner's rule vs the closed form: rounding only) from one start.
        assert a["reward"] == pytest.approx(b["reward"], rel=1e-9, abs=1e-12)
        assert a["s_over_v0"] == pytest.approx(b["s_over_v0"], rel=1e-12)


def test_a_ppo_run_brings_its_observation_layout_and_substeps(tmp_path):
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from flockenv.wrappers import FlockVecEnv

    feats = ["nbr_speed", "alignment"]
    venv = FlockVecEnv([{"L": 3, "max_cycles": 5, "features": feats, "substeps": 2}], seed=0)
    run = tmp_path / "ppo_x"
    run.mkdir()
    PPO("MlpPolicy", venv, n_steps=8, batch_size=27, seed=0).save(run / "model.zip")
    env = {"features": feats, "substeps": 2, "a_max": 5.0, "T": 0.01}
    (run / "run.json").write_text(json.dumps({"env": env, "action_scale": 0.1}))
    resolved = resolve_policy(parse_policy(str(run)), v0=1.0)
    assert resolved.env_kwargs == {"features": feats, "substeps": 2, "a_max": 5.0}
    cfg = tiny(
        tmp_path, "thermalize.policy_time=0.2", "sizes=[3]", "seeds=[0]", policies=[str(run)]
    )
    rec = by_label(run_all(cfg, progress=False), "ppo ppo_x")[0]
    assert (rec["kind"], rec["substeps"], rec["steps"], rec["burn_in_steps"]) == ("ppo", 2, 20, 10)
    assert math.isfinite(rec["reward"]) and not rec["terminated"]


def test_policy_runs_in_worker_processes_give_the_records_of_one_process(tmp_path):
    def strip(records):
        return [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records]

    one = run_all(tiny(tmp_path, "thermalize.policy_time=0.1", policies=[LINEAR]), progress=False)
    cfg = tiny(
        tmp_path,
        "thermalize.policy_time=0.1",
        "workers=2",
        f"output={tmp_path / 'w2'}",
        policies=[LINEAR],
    )
    two = run_all(cfg, progress=False)
    assert repr(strip(two)) == repr(strip(one))
    assert sum(r["label"] == LINEAR for r in two) == 2


def test_policy_runs_in_lock_step_give_the_records_of_one_run_each(tmp_path):
    # Two policies x two seeds at 3^3 in one batch (burn-ins together, then episodes)
    # against one run_policy call each: every record bitwise the same but the walls.
    def strip(records):
        return [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records]

    pols = [LINEAR, f"{HELPERS}:linear_v1"]
    one = tiny(tmp_path, "thermalize.policy_time=0.3", "batch=1", policies=pols)
    many = tiny(
        tmp_path,
        "thermalize.policy_time=0.3",
        "batch=8",
        f"output={tmp_path / 'b8'}",
        policies=pols,
    )
    jobs = make_jobs(many)
    groups = batches(jobs, many.batch, many.batch_max_n)
    policy_groups = [g for g in groups if "policy" in jobs[g[0]]]
    assert [len(g) for g in policy_groups] == [4]  # one size, one burn-in, one layout
    a, b = run_all(one, progress=False), run_all(many, progress=False)
    assert repr(strip(b)) == repr(strip(a))
    assert sum("burn_in_time" in r for r in b) == 4


def test_policy_jobs_batch_only_with_the_same_burn_in_and_layout(tmp_path):
    cfg = tiny(tmp_path, "batch=8", policies=[LINEAR])
    jobs = make_jobs(cfg)
    pol = [j for j in jobs if "policy" in j]
    other = dict(pol[1], burn_in_physics_steps=pol[1]["burn_in_physics_steps"] + 1)
    groups = batches([pol[0], other], 8)
    assert groups == [[0], [1]]
    assert batches(pol, 8, max_n=10) == [[0], [1]]  # more birds than max_n: alone


def test_a_baseline_spec_is_the_builtin_law_through_the_policy_path(tmp_path):
    # baseline:linear:g=1 as a policy, no burn-in, from its own warm start: the built-in
    # run bit for bit (as the importable linear helper above), under its own label.
    spec = "baseline:linear:g=1"
    assert spec_kind(spec) == "baseline"
    cfg = tiny(tmp_path, "thermalize.policy_time=0", policies=[spec])
    records = run_all(cfg, progress=False)
    builtin, policy = by_label(records, "linear g=1"), by_label(records, "linear g=1 (policy)")
    assert len(policy) == 2 and {r["kind"] for r in policy} == {"baseline"}
    for a, b in zip(builtin, policy, strict=True):
        assert {k: a[k] for k in MEASURED} == {k: b[k] for k in MEASURED}


@pytest.mark.parametrize(
    "spec, match",
    [("baseline:nope", "controller name"), ("baseline:linear:k=1", "k"), ("baseline:", "NAME")],
)
def test_a_bad_baseline_spec_is_a_config_error_naming_it(spec, match):
    with pytest.raises(ConfigError, match=match) as info:
        parse_policy(spec)
    assert spec in str(info.value)
