"""The flock_v2 evaluation: its protocol comes from the task, one source with the env."""

from pathlib import Path

import pytest

from baselines.evaluate.config import EpisodeSpec, ThermalizeSpec, load_config
from baselines.evaluate.run import make_jobs, run_all
from flockenv import flock_v2
from flockenv.env.config import FLOCK_V2_EPISODE, FLOCK_V2_THERMALIZE

ROOT = Path(__file__).resolve().parents[2]
V1 = ROOT / "configs/eval/flock_v1.yaml"
V2 = ROOT / "configs/eval/flock_v2.yaml"


def test_the_v2_evaluation_takes_its_protocol_from_the_task():
    cfg = load_config(V2)
    assert cfg.task == "flock_v2"
    assert cfg.episode == EpisodeSpec(**FLOCK_V2_EPISODE)
    assert cfg.thermalize == ThermalizeSpec(**FLOCK_V2_THERMALIZE)
    for size in cfg.sizes:
        kwargs = size.env_kwargs()
        # The evaluation's episodes are the env's own max_cycles at every size ...
        assert cfg.episode.steps(size.N) == flock_v2.config(**kwargs).max_cycles
        # ... and the reference's warm start (where policies start) is the env's default.
        ref = cfg.env_config(size, cfg.reference_spec(), 0, 1)
        env = flock_v2.config(**kwargs)
        for key in ("warm_start", "warm_start_lam", "warm_start_time", "substeps", "corr_every"):
            assert getattr(ref, key) == getattr(env, key), key
    assert [cfg.episode.steps(z.N) for z in cfg.sizes] == [20_000, 2002]
    assert cfg.thermalize.policy_target() == 200.0


def test_a_given_section_overrides_the_tasks_field_by_field():
    cfg = load_config(V2, ["episode.max_steps=50", "thermalize.min_time=1"])
    assert cfg.episode == EpisodeSpec(2000, 50, 2.05e6)
    assert cfg.thermalize.min_time == 1 and cfg.thermalize.marginal_time == 200.0
    # flock_v0 and flock_v1 have no task protocol: their defaults stay EpisodeSpec's.
    v1 = load_config(V1, ["episode=null"])
    assert v1.episode == EpisodeSpec()


TINY = [
    "controllers=[{name: linear, g: 0.3}, {name: marginal, lam: 0.01}, {name: zero}]",
    "sizes=[3]",
    "seeds=[1, 0]",
    "workers=1",
    "batch=1",
    "episode.min_steps=30",
    "episode.max_steps=30",
    "episode.particle_steps=1",
    "thermalize.min_time=1",
    "thermalize.marginal_time=2",
    "thermalize.relax_factor=0.3",
    "thermalize.max_particle_steps=1e6",
]
#: flock_v2's protocol spelled out on flock_v1 (the env part; the sections are in TINY).
V1_AS_V2 = [
    "env.substeps=10",
    "env.corr_every=10",
    "env.corr_method=exact",
    "env.warm_start=marginal",
    "env.warm_start_lam=0.01",
    "env.warm_start_time=200.0",
]


def _strip(records):
    return [{k: v for k, v in r.items() if not k.startswith("wall_")} for r in records]


@pytest.mark.parametrize("policy", [False, True])
def test_task_flock_v2_gives_the_records_of_flock_v1_with_the_protocol_spelled_out(
    tmp_path, policy
):
    pols = ["tests.baselines.policy_helpers:linear"] if policy else []
    common = [*TINY, f"cache_dir={tmp_path / 'cache'}", "thermalize.policy_time=0.5"]
    v2 = load_config(V2, [*common, f"output={tmp_path / 'v2'}"], policies=pols)
    v1 = load_config(V1, [*common, *V1_AS_V2, f"output={tmp_path / 'v1'}"], policies=pols)
    assert [j["env"] for j in make_jobs(v2)] == [j["env"] for j in make_jobs(v1)]
    got2, got1 = run_all(v2, progress=False), run_all(v1, progress=False)
    assert repr(_strip(got2)) == repr(_strip(got1))  # repr: NaN params compare equal
    assert {r["steps"] for r in got2} == {30} and all(
        r["episode_time"] == pytest.approx(3.0) for r in got2
    )
