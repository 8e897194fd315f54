"""Agents and envs from outside the package: a fixture package, installed for real
(pip, into a folder of its own on the path), is swept end to end."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pandas as pd
import pytest

from agents import plugins
from sweeper.cli import main
from tests.conftest import SWEEPER, run_env

FIXTURE = Path(__file__).parent / "fixtures" / "toy_plugin"
SPACE = """\
name: hill
agent: hill_climb
env: {id: ToyCorridor-v0, package: toy_plugin.corridor}
trials: 4
seed: 5
eval_episodes: 5
budget: {max_episodes: 30}
params:
  noise: {low: 0.1, high: 2.0, log: true}
leaderboard: {top: 2, seeds: 2}
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """toy-sweeper-plugin installed for real, into a folder of its own."""
    root = tmp_path_factory.mktemp("plugin")
    source = shutil.copytree(FIXTURE, root / "source")  # its build files stay out of tests/
    target = root / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--target", str(target), str(source)],
                   check=True, capture_output=True)  # fmt: skip
    return target


@pytest.fixture(scope="module")
def plugin_env(installed) -> dict[str, str]:
    """The environment of a user who installed toy-sweeper-plugin."""
    return {**run_env(), "PYTHONPATH": str(installed)}


@pytest.fixture
def on_path(installed, monkeypatch):
    """The plugin importable in this process, and forgotten afterwards."""
    monkeypatch.syspath_prepend(str(installed))
    forget = (plugins.registered.cache_clear, plugins.outside_agent.cache_clear)
    for clear in forget:  # what an earlier test's lookups cached, without the plugin
        clear()
    yield
    for clear in forget:
        clear()
    for name in [name for name in sys.modules if name.split(".")[0] == "toy_plugin"]:
        del sys.modules[name]
    gym.registry.pop("ToyCorridor-v0", None)


def sweeper(env: dict[str, str], *args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([SWEEPER, *args], env=env, cwd=cwd, capture_output=True, text=True)


def test_an_installed_agent_and_env_are_swept_reported_and_replayed(plugin_env, on_path,
                                                                     tmp_path, capsys):  # fmt: skip
    results = tmp_path / "results"
    assert main(["list", "--results", str(results)]) == 0
    line = next(row for row in capsys.readouterr().out.splitlines() if "hill_climb" in row)
    assert "toy-sweeper-plugin (toy_plugin.agent:HILL_CLIMB)" in line

    # The sweep runs as a user's would: its own process and workers find the plugin.
    (tmp_path / "hill.yaml").write_text(SPACE)
    run = sweeper(plugin_env, "run", "hill.yaml", "--workers", "2", "--results", "results",
                  cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    folder = results / "hill"
    board = pd.read_csv(folder / "leaderboard.csv")
    assert len(board) == 2 and board["Runs"].tolist() == [2, 2]
    record = json.loads((folder / "trials" / "0" / "config.json").read_text())
    assert record["agent"] == "hill_climb"
    assert record["env"] == {"id": "ToyCorridor-v0", "kwargs": {}, "package": "toy_plugin.corridor"}
    # "Solved" is the env's own reward_threshold (0.9), not LunarLander's 200.
    assert main(["report", "hill", "--results", str(results)]) == 0
    assert "Solved = Average >= 0.9)" in capsys.readouterr().out

    assert main(["replay", "hill", "--trial", "1", "--episodes", "2", "--results",
                 str(results)]) == 0  # fmt: skip
    out = capsys.readouterr().out
    episodes = [line for line in out.splitlines() if line.startswith("episode")]
    assert len(episodes) == 2
    for line in episodes:  # "episode 0: return 0.94 (its evaluation: 0.94)": the same episode
        played, evaluated = line.split("return ")[1].rstrip(")").split(" (its evaluation: ")
        assert played == evaluated

    # Without the package on the path, the sweep's agent is one clear line.
    alone = sweeper(run_env(), "report", "hill", "--results", "results", cwd=tmp_path)
    assert alone.returncode == 2 and alone.stderr.count("\n") == 1
    assert "sweep.json: agent: unknown agent 'hill_climb'; known agents: dqn" in alone.stderr


def test_an_agent_and_an_env_named_by_module_train_and_plan(on_path, tmp_path, capsys):
    out = tmp_path / "trained"
    assert main(["train", "toy_plugin.agent:HILL_CLIMB", "--env",
                 "toy_plugin.corridor:ToyCorridor-v0", "--episodes", "20", "--out",
                 str(out)]) == 0  # fmt: skip
    assert json.loads((out / "config.json").read_text())["agent"] == "toy_plugin.agent:HILL_CLIMB"
    assert (out / "curves.png").stat().st_size > 0

    space = SPACE.replace("agent: hill_climb", "agent: toy_plugin.agent:HILL_CLIMB").replace(
        "{id: ToyCorridor-v0, package: toy_plugin.corridor}", "toy_plugin.corridor:ToyCorridor-v0"
    )
    (tmp_path / "named.yaml").write_text(space)
    capsys.readouterr()
    assert main(["plan", str(tmp_path / "named.yaml")]) == 0
    plan = capsys.readouterr().out
    assert "agent: toy_plugin.agent:HILL_CLIMB" in plan
    assert "package: toy_plugin.corridor" in plan


@pytest.mark.parametrize(
    ("agent", "env", "message"),
    [
        ("toy_plugin.agent:NOPE", "CartPole-v1", "module toy_plugin.agent has no NOPE"),
        ("toy_plugin.agent:HILL_CLIMB", "CartPole-v1", None),  # fits: planned
        ("toy_plugin.agent:LinearPolicy", "CartPole-v1", "is a type, expected an agents.AgentSpec"),
        (
            "toy_plugin.agent:FROM_A_LATER_CONTRACT",
            "CartPole-v1",
            "was written for agent contract 2; this sweeper has contract 1",
        ),
        ("no_such_package.agents:X", "CartPole-v1", "no module named no_such_package"),
        ("../../etc:passwd", "CartPole-v1", "expected package.module:NAME"),
        ("hill_climb", "LunarLander-v3", None),
        ("sarsa_tabular", "CartPole-v1", "sarsa_tabular needs LunarLander; CartPole-v1 is"),
        ("dqn", "toy_plugin.absent:Corridor-v0", "env.package: toy_plugin.absent: no module"),
        ("dqn", "Corridor-v9", "unknown Gymnasium environment 'Corridor-v9' (a package"),
    ],
)
def test_an_unfit_agent_or_env_is_one_line_and_writes_nothing(on_path, tmp_path, capsys, agent,
                                                              env, message):  # fmt: skip
    space = tmp_path / "bad.yaml"
    space.write_text(f"agent: {agent}\nenv: {env}\ntrials: 2\nbudget: {{max_episodes: 2}}\n")
    if message is None:
        assert main(["plan", str(space)]) == 0
        return
    assert main(["plan", str(space)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert main(["run", str(space), "--results", str(tmp_path / "results")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "results").exists()
