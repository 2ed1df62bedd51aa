"""The newcomer recipes of ``docs/recipes.md``, run verbatim from the markdown file.

Every fenced ``python`` block of ``docs/recipes.md`` follows a ``<!-- recipe: NAME -->``
marker; this module reads the blocks from the file and ``exec``s them in a scratch
folder, so the documentation cannot drift from the code. The ``bash`` block's
``flockenv train`` line is run too (in process, output redirected to ``tmp_path``).
"""

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RECIPES = ROOT / "docs" / "recipes.md"
MARKER = re.compile(r"<!-- recipe: ([\w-]+) -->\n```python\n(.*?)\n```", re.DOTALL)


def _recipes() -> dict[str, str]:
    return dict(MARKER.findall(RECIPES.read_text()))


def _run(name, tmp_path, monkeypatch) -> dict:
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": f"recipe_{name.replace('-', '_')}"}
    exec(compile(_recipes()[name], f"{RECIPES}:{name}", "exec"), namespace)  # noqa: S102
    return namespace


def test_every_python_block_is_a_marked_recipe():
    text = RECIPES.read_text()
    assert text.count("```python") == len(MARKER.findall(text))
    assert set(_recipes()) == {"train-save-load-evaluate", "pettingzoo-loop", "record-gif"}
    assert "tests/agents/test_train_examples.py" in text  # the doc says it is tested


def test_recipe_train_save_load_evaluate(tmp_path, monkeypatch, capsys):
    ns = _run("train-save-load-evaluate", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    assert "PPO" in out and "linear g=0.1" in out and out.count("return") == 2
    assert (tmp_path / "ppo_flock.zip").exists()
    assert ns["model"].num_timesteps == 1008
    assert ns["linear"].v0 == ns["env"].config.v0
    for res in (ns["ppo_result"], ns["linear_result"]):
        assert res["steps"] == 20 and res["N"] == 27 and np.isfinite(res["return"])
    # The loaded model is the trained one.
    obs = np.full((4, 5), 1.0, dtype=np.float32)
    np.testing.assert_array_equal(
        ns["loaded"].predict(obs, deterministic=True)[0],
        ns["model"].predict(obs, deterministic=True)[0],
    )


def test_recipe_pettingzoo_loop(tmp_path, monkeypatch, capsys):
    ns = _run("pettingzoo-loop", tmp_path, monkeypatch)
    out = capsys.readouterr().out
    assert "corr_term" in out and "drift_term" in out and "team_reward" in out
    team = ns["team"]
    assert team["cycle"] == 20 and not ns["env"].agents
    # flock_v1's loop: the controller acts for the env's v0 (0.1), not flock_v0's 1.
    assert ns["env"].metadata["name"] == "flock_v1"
    assert ns["controller"].v0 == ns["env"].config.v0 == 0.1
    assert "xi_ratio" in team and "credit" not in team
    assert team["team_reward"] == pytest.approx(team["corr_term"] + team["drift_term"])
    assert float(ns["rewards"]["bird_0"]) == pytest.approx(team["team_reward"], rel=1e-6)
    assert np.isfinite(ns["episode_return"])


def test_recipe_record_gif(tmp_path, monkeypatch, capsys):
    from PIL import Image

    ns = _run("record-gif", tmp_path, monkeypatch)
    assert "flock.gif" in capsys.readouterr().out
    path = tmp_path / "flock.gif"
    assert ns["path"].resolve() == path.resolve()
    with Image.open(path) as img:
        assert img.format == "GIF" and img.size == (160, 160)
        assert img.n_frames == 16  # the reset frame + one every 2 of 30 steps


def test_cli_and_tensorboard_lines(tmp_path, capsys):
    from agents import train

    bash = re.search(r"```bash\n(.*?)\n```", RECIPES.read_text(), re.DOTALL).group(1)
    train_line, tb_line = bash.splitlines()
    args = shlex.split(train_line)
    assert args[:2] == ["flockenv", "train"]
    folder = args[args.index("--out") + 1]
    assert tb_line == f"tensorboard --logdir {folder}/tb"
    args[args.index("--out") + 1] = str(tmp_path / "smoke")
    assert train.main([str(ROOT / a) if a.endswith(".yaml") else a for a in args[2:]]) == 0
    assert "agent-steps" in capsys.readouterr().out
    assert len(list((tmp_path / "smoke" / "tb").glob("events.out.tfevents*"))) == 1
