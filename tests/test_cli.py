"""The command line: train, help, list, report, and one-line errors for bad flags."""

from __future__ import annotations

import importlib
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

from sweeper.cli import main
from sweeper.space import load_space
from tests.conftest import SWEEPER, run_env

TINY = [
    "--steps",
    "600",
    "--eval-episodes",
    "3",
    "--set",
    "learning_starts=100",
    "--set",
    "buffer_size=1000",
    "--set",
    "hidden_size=16",
]


def test_train_writes_trial_artifacts_and_prints_the_eval_mean(tmp_path, capsys):
    out = tmp_path / "run"
    args = [
        "train",
        "dqn",
        "--set",
        "lr=5e-4",
        "--set",
        "batch_size=32",
        "--seed",
        "3",
        "--out",
        str(out),
        *TINY,
    ]
    assert main(args) == 0
    printed = capsys.readouterr().out
    returns = np.load(out / "eval.npy")
    assert len(returns) == 3
    assert f"greedy evaluation mean over 3 episodes: {returns.mean():.2f}" in printed
    record = json.loads((out / "config.json").read_text())
    assert record["config"]["lr"] == 5e-4 and record["config"]["batch_size"] == 32
    assert record["seed"] == 3 and record["budget"]["max_steps"] == 600
    assert {p.name for p in out.iterdir()} >= {"scores.npy", "losses.npy", "weights.pt"}
    # The same command again reuses the finished run.
    assert main(args) == 0
    assert "already trained" in capsys.readouterr().out


def test_train_ddqn_on_a_windy_lander(tmp_path, capsys):
    out = tmp_path / "ddqn"
    assert main(["train", "ddqn", "--env-set", "enable_wind=true", "--out", str(out), *TINY]) == 0
    record = json.loads((out / "config.json").read_text())
    assert record["config"]["double"] is True
    assert record["env"] == {"id": "LunarLander-v3", "kwargs": {"enable_wind": True}}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "lr=abc"], "--set lr: expected a number, got 'abc'"),
        (
            ["--set", "learning_rate=0.1"],
            "--set learning_rate: unknown hyperparameter of DQNConfig",
        ),
        (["--set", "gamma=2"], "--set gamma: expected a value >= 0.0 and <= 1.0, got 2.0"),
        (["--set", "lr"], "--set 'lr': expected KEY=VALUE"),
        (["--steps", "0"], "--steps: expected a positive integer, got 0"),
        (["--env", "NoSuchEnv-v0"], "--env NoSuchEnv-v0:"),
        (["--env-set", "enable_wnd=true"], "--env-set: LunarLander-v3 rejected them"),
        (["--eval-episodes", "0"], "--eval-episodes: expected a positive integer, got 0"),
    ],
)
def test_bad_train_flags_are_one_line_and_exit_2(args, message, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["train", "dqn", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()


def test_train_unknown_agent(capsys):
    assert main(["train", "ppo"]) == 2
    assert "unknown agent 'ppo'; known agents: dqn, ddqn, random" in capsys.readouterr().err


def test_report_unknown_sweep_names_the_existing_ones(results, capsys):
    assert main(["report", "nope", "--results", str(results)]) == 2
    assert "unknown sweep 'nope'" in capsys.readouterr().err


def test_bad_run_flags(results, capsys):
    assert main(["run", "smoke", "--results", str(results), "--workers", "0"]) == 2
    assert "--workers: expected a positive integer, got 0" in capsys.readouterr().err
    assert main(["run", "smoke", "--results", str(results), "--side-by-side", "0"]) == 2
    assert "--side-by-side: expected a positive integer, got 0" in capsys.readouterr().err
    # --side-by-side's old name is still taken, and says the new one
    assert main(["run", "smoke", "--results", str(results), "--population", "0"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "sweeper: warning: --population is now --side-by-side; the old name will go",
        "sweeper: error: --side-by-side: expected a positive integer, got 0",
    ]
    assert main(["run", "smoke", "--results", str(results), "--name", "../x"]) == 2
    assert "--name: expected letters" in capsys.readouterr().err
    assert list(results.iterdir()) == []


def test_list_shows_spaces_and_sweeps(results, capsys):
    assert main(["list", "--results", str(results)]) == 0
    out = capsys.readouterr().out
    assert "random_dqn" in out and "grid_epsilon" in out and "none yet" in out


@pytest.mark.parametrize(
    "command", ["run", "plan", "report", "plot", "replay", "train", "worker", "list"]
)
def test_every_command_has_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0
    assert "usage: sweeper" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--set", "lr=nan"], "--set lr: expected a finite number, got 'nan'"),
        (["--set", "tau=.inf"], "--set tau: expected a finite number, got inf"),
        (
            ["--env", "Pendulum-v1"],
            "--env Pendulum-v1: dqn needs a discrete action space; "
            "Pendulum-v1 has Box(-2.0, 2.0, (1,), float32)",
        ),
        (
            ["--env-set", "continuous=true"],
            "--env LunarLander-v3: dqn needs a discrete action space; "
            "LunarLander-v3 has Box(-1.0, 1.0, (2,), float32)",
        ),
        (
            ["--set", "buffer_size=1000000000000"],
            "--set: a trial would need 69.1 TiB of memory (replay buffer 69.1 TiB, ",
        ),
    ],
)
def test_train_refuses_what_plan_refuses(args, message, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["train", "dqn", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()


def test_train_an_agent_that_needs_lunar_lander_elsewhere(tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["train", "mcts", "--env", "CartPole-v1", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        "sweeper: error: --env CartPole-v1: mcts needs LunarLander; CartPole-v1 is CartPoleEnv\n"
    )
    assert not out.exists()


def test_set_values_are_read_without_yaml_aliases(tmp_path, capsys):
    # An alias bomb in a flag: 9**8 lists once expanded; refused as YAML, so it
    # stays the string it was typed as, shown as a short excerpt.
    bomb = "[&a [1,1,1,1,1,1,1,1,1]"
    for level in "bcdefgh":
        bomb += f", &{level} [" + ", ".join([f"*{chr(ord(level) - 1)}"] * 9) + "]"
    bomb += "]"
    out = tmp_path / "never"
    assert main(["train", "dqn", "--out", str(out), "--set", f"hidden_sizes={bomb}"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(
        "sweeper: error: --set hidden_sizes: expected a list of integers, got '[&a"
    )
    assert err.count("\n") == 1 and len(err) < 200 and not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--seed", "99999999999999999999"], "--seed: expected at most 4294967295"),
        (["--episodes", "0"], "--episodes: expected a positive integer, got 0"),
        (["--set", "lr=0.001", "--set", "lr=0.002"], "--set 'lr': given twice"),
        (["--env-set", "enable_wind=true", "--env-set", "wind_power=.nan"],
         "--env-set wind_power: expected a finite number, got nan"),
        (["--eval-episodes", "100000"], "--eval-episodes: expected at most 10000"),
    ],
)  # fmt: skip
def test_train_refuses_bad_flags_before_training(args, message, tmp_path, capsys):
    out = tmp_path / "never"
    assert main(["train", "dqn", "--steps", "300", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert not out.exists()


@pytest.mark.parametrize("kind", ["file", "folder", "root", "unwritable"])
def test_train_never_replaces_what_is_at_its_out_path(kind, tmp_path, capsys):
    out = {"file": tmp_path / "notes.txt", "folder": tmp_path / "mine", "root": Path("/"),
           "unwritable": Path("/proc/no-such-place/run")}[kind]  # fmt: skip
    if kind == "file":
        out.write_text("keep me\n")
    if kind == "folder":
        out.mkdir()
        (out / "thesis.tex").write_text("keep me\n")
    assert main(["train", "dqn", "--steps", "300", "--eval-episodes", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sweeper: error: --out")
    assert not list(tmp_path.glob("*.replaced-*"))  # nothing moved aside
    if kind == "file":
        assert out.read_text() == "keep me\n"
    if kind == "folder":
        assert [p.name for p in out.iterdir()] == ["thesis.tex"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["run", "smoke", "--results", ""], "run: argument --results: expected a folder"),
        (["run", "smoke", "--workers", "abc"], "run: argument --workers: invalid int value"),
        (["run", "smoke", "--workers", "100000"], "--workers: expected at most"),
        (["run", "smoke", "--side-by-side", "100000000"], "--side-by-side: expected at most 1000"),
        (
            ["replay", "smoke", "--trial", "0", "--seed", "-1"],
            "--seed: expected a non-negative integer",
        ),
        (["run", "smoke", "--seed", "-1"], "--seed: expected a non-negative integer"),
        (["run", "smoke", "--seed", str(2**70)], "--seed: expected at most 4294967295"),
        (["plan", "smoke", "--seed", "abc"], "plan: argument --seed: invalid int value"),
        (["bogus"], "argument COMMAND: invalid choice: 'bogus'"),
        ([], "the following arguments are required: COMMAND"),
        (["report", "--results", "r" * 300], "a path with a name of 300 bytes (at most 255)"),
        (["report", "x" * 5000], "sweep: expected the name of a sweep in results, got 'xxx"),
        (["plan", "x" * 300], "unknown search space"),
        (["replay", "x" * 5000], "File name too long"),
        (["train", "dqn", "--set", "a\nb=1"], "--set a\\nb: unknown hyperparameter"),
        (["train", "dqn", "--env-set", "gravity=abc"], "--env-set: LunarLander-v3 rejected them"),
        (
            ["run", "smoke", "--name", "n" * 300],
            "--name: expected letters, digits, '_', '-' or '.' (at most 100)",
        ),
    ],
)
def test_every_flag_error_is_one_line(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a stray write would land here
    try:
        code = main(argv)
    except SystemExit as exited:  # argparse's own errors leave through exit()
        code = exited.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("sweeper: error: ") and err.count("\n") == 1, err
    assert message in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("variable", "value", "expected"),
    [
        ("SWEEPER_GRACE_S", "abc", "expected a number of seconds above 0"),
        ("SWEEPER_GRACE_S", "nan", "expected a number of seconds above 0"),
        ("SWEEPER_HEARTBEAT_S", "0", "expected a number of seconds of at least 0.1"),
        ("SWEEPER_HEARTBEAT_S", "1e-300", "expected a number of seconds of at least 0.1"),
        ("SWEEPER_PROGRESS_S", "-inf", "expected a number of seconds of at least 0.1"),
        ("SWEEPER_CONNECT_WAIT_S", "-1", "expected a number of seconds of at least 0"),
        ("SWEEPER_MAX_DEATHS", "2.5", "expected an integer of at least 1"),
        ("SWEEPER_MAX_DEATHS", "0", "expected an integer of at least 1"),
        ("SWEEPER_GRACE_S", "9" * 5000, "expected a number of seconds above 0"),
        ("SWEEPER_GRACE_S", "10", "SWEEPER_GRACE_S (10 s) must be longer than "
                                  "SWEEPER_HEARTBEAT_S (20 s)"),
    ],
)  # fmt: skip
def test_a_bad_setting_in_the_environment_is_one_line_and_exit_2(monkeypatch, capsys, variable,
                                                                 value, expected):  # fmt: skip
    from sweeper import settings

    monkeypatch.setenv(variable, value)
    try:
        with pytest.raises(SystemExit) as stopped:
            importlib.reload(settings)
    finally:
        monkeypatch.delenv(variable)
        importlib.reload(settings)
    err = capsys.readouterr().err
    assert stopped.value.code == 2
    assert err.startswith(f"sweeper: error: {variable}") and err.count("\n") == 1, err
    assert expected in err and len(err) < 300


def test_settings_in_the_environment_are_read_and_an_empty_one_is_the_default(monkeypatch):
    from sweeper import settings

    monkeypatch.setenv("SWEEPER_MAX_DEATHS", "3")
    monkeypatch.setenv("SWEEPER_GRACE_S", " ")
    try:
        importlib.reload(settings)
        assert (settings.MAX_DEATHS, settings.GRACE_S) == (3, 120.0)
    finally:
        monkeypatch.delenv("SWEEPER_MAX_DEATHS")
        monkeypatch.delenv("SWEEPER_GRACE_S")
        importlib.reload(settings)
    assert settings.MAX_DEATHS == 10


def test_a_nan_grace_stops_the_command_before_it_runs(tmp_path):
    # Read at import: no command of a process that reads it can start.
    done = subprocess.run([SWEEPER, "plan", "smoke"], env={**run_env(), "SWEEPER_GRACE_S": "nan"},
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == ("sweeper: error: SWEEPER_GRACE_S='nan': expected a number of seconds "
                           "above 0\n")  # fmt: skip


def test_seed_flag_runs_a_space_at_another_sweep_seed_under_its_own_name(tmp_path, capsys):
    """`--seed N` puts N in place of the space's seed (plan shows it) and names the
    sweep <space>_seed<N>, beside the space's own sweep; --name still wins."""
    own = load_space("smoke").seed
    assert own not in (3, 4)
    assert main(["plan", "smoke", "--seed", "3"]) == 0
    planned = capsys.readouterr().out
    assert planned.startswith("name: smoke_seed3\n") and "\nseed: 3\n" in planned
    results = tmp_path / "results"
    where = ["--results", str(results), "--storage", f"sqlite:///{tmp_path / 'sweeps.db'}"]
    assert main(["create", "smoke", "--seed", "3", *where]) == 0
    assert main(["create", "smoke", *where]) == 0
    assert main(["create", "smoke", "--seed", "4", "--name", "mine", *where]) == 0
    capsys.readouterr()
    seeds = {p.parent.name: json.loads(p.read_text())["space"]["seed"]
             for p in results.glob("*/sweep.json")}  # fmt: skip
    assert seeds == {"smoke_seed3": 3, "smoke": own, "mine": 4}
    # the same command again is the same sweep, changed in nothing
    assert main(["create", "smoke", "--seed", "3", *where]) == 0
    assert "sweep smoke_seed3 in sqlite" in capsys.readouterr().out
    assert sorted(p.name for p in results.iterdir()) == ["mine", "smoke", "smoke_seed3"]
