"""Plugins that misbehave (``tests/misbehaving.py``) fail their own trial, never the
worker, the sweep or their neighbours: an env that never ends, an impossible
result, an agent that ignores its budget, exits or raises KeyboardInterrupt, and
an env that breaks for one member of a shared population."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from optuna.trial import TrialState

from agents import Budget, EnvSpec, make_config
from agents.dqn import DQNLearner, train_population
from agents.population import Population
from sweeper.run.claims import MAX_ATTEMPTS
from sweeper.run.trial import TrialFailed, TrialPool, TrialSpec, run_trial
from tests.conftest import ROOT, SWEEPER, run_env
from tests.test_sweep import trials_of

TIMEOUT_S = 120  # each command ends in seconds; before the fixes, some hung forever
MISBEHAVING = """\
name: {name}
agent: tests.misbehaving:MISBEHAVING
env: CartPole-v1
trials: 1
seed: 1
eval_episodes: 2
budget: {{max_steps: 200}}
fixed: {{mode: {mode}}}
params: {{}}
"""

DQN = """\
name: {name}
agent: dqn
env: {env}
trials: {trials}
seed: 1
eval_episodes: 2
budget: {{max_steps: 300}}
fixed: {{learning_starts: 50, buffer_size: 1000, hidden_size: 16}}
params: {{lr: [0.001, 0.0005]}}
"""


def sweeper(*args: str, cwd: Path, timeout: float = TIMEOUT_S,
            env: dict[str, str] | None = None) -> subprocess.CompletedProcess:  # fmt: skip
    """A command as a user runs it, with the repository (and so ``tests.misbehaving``) on
    the path; TimeoutExpired (a failure) where it would hang."""
    env = {**run_env(), "PYTHONPATH": str(ROOT), **(env or {})}
    return subprocess.run([SWEEPER, *args], env=env, cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


def test_an_env_that_never_ends_is_cut_and_says_so_in_one_line(tmp_path):
    train = sweeper("train", "dqn", "--env", "tests.misbehaving:Endless-v0", "--steps", "300",
                    "--eval-episodes", "2", "--out", "steps", cwd=tmp_path)  # fmt: skip
    assert train.returncode == 0, train.stderr
    warning = ("sweeper: warning: env Endless-v0 sets no episode limit: its episodes are cut "
               "at 10,000 steps (env kwargs max_episode_steps: N sets another)\n")  # fmt: skip
    assert train.stderr == warning
    assert json.loads((tmp_path / "steps" / "result.json").read_text())["steps"] == 300
    # An episode budget ends too, at the limit the env's kwargs set, and says nothing.
    train = sweeper("train", "dqn", "--env", "tests.misbehaving:Endless-v0", "--episodes", "3",
                    "--env-set", "max_episode_steps=40", "--eval-episodes", "2", "--out",
                    "episodes", cwd=tmp_path)  # fmt: skip
    assert train.returncode == 0 and train.stderr == "", train.stderr
    result = json.loads((tmp_path / "episodes" / "result.json").read_text())
    assert (result["episodes"], result["steps"]) == (3, 120)
    # A limit of none in the kwargs is no limit: the cap stays, and says so.
    train = sweeper("train", "dqn", "--env", "tests.misbehaving:Endless-v0", "--episodes", "1",
                    "--env-set", "max_episode_steps=null", "--eval-episodes", "1", "--out",
                    "none", cwd=tmp_path)  # fmt: skip
    assert train.returncode == 0 and train.stderr == warning, train.stderr
    assert json.loads((tmp_path / "none" / "result.json").read_text())["steps"] == 10_000
    # A sweep's training, evaluation and replay end as well.
    endless = "tests.misbehaving:Endless-v0"
    (tmp_path / "endless.yaml").write_text(DQN.format(name="endless", env=endless, trials=2))
    run = sweeper("run", "endless.yaml", "--workers", "1", "--results", "results", cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.stderr.count(warning) == 1
    replay = sweeper("replay", "endless", "--trial", "0", "--episodes", "1", "--results",
                     "results", cwd=tmp_path)  # fmt: skip
    assert replay.returncode == 0, replay.stderr
    assert [t.state for t in trials_of(tmp_path / "results" / "endless", "endless")] == [
        TrialState.COMPLETE
    ] * 2


@pytest.mark.parametrize(
    ("mode", "reason"),
    [
        ("huge_steps", "returned an impossible result: steps: it trained 1,000,000,000,000,000,"),
        ("overrun", "returned an impossible result: steps: it trained 6"),
        ("sys_exit", "failed: its agent or env called sys.exit(3)"),
        ("keyboard_interrupt", "failed: its agent or env raised KeyboardInterrupt"),
        ("base_exception", "failed: tests.misbehaving.PluginsOwn: a plugin's own BaseException"),
        ("bad_losses", "returned an impossible result: losses: expected None or a 1-d array"),
        ("bad_weights", "returned an impossible result: weights: expected None or a dict"),
    ],
)
def test_a_plugin_that_misbehaves_in_train_fails_its_own_trial(tmp_path, mode, reason):
    (tmp_path / "space.yaml").write_text(MISBEHAVING.format(name=mode, mode=mode))
    run = sweeper("run", "space.yaml", "--workers", "1", "--results", "results", cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Traceback" not in run.stdout + run.stderr
    assert "died" not in run.stdout
    failed = [line for line in run.stdout.splitlines() if " failed: " in line]
    assert len(failed) == 2 and all(reason in line for line in failed), run.stdout
    assert failed[0].endswith("; queued for one retry")
    trials = trials_of(tmp_path / "results" / mode, mode)
    assert [t.state for t in trials] == [TrialState.FAIL, TrialState.FAIL]
    assert "1/1 trials finished (1 failed)" in run.stdout


@pytest.mark.parametrize(
    ("mode", "death"),
    [("os_exit", "exited (exit code 0) while it held trials"),
     ("os_exit_4", "died (exit code 4); its 1 running trial(s) are queued for a retry")],
    ids=["code 0", "code 4 with room on the disk"],
)  # fmt: skip
def test_a_worker_that_exits_while_it_holds_a_trial_is_a_death(tmp_path, mode, death):
    """``os._exit`` in ``train``: the worker ends with the exit code of a finished one (0), or
    of one that found the disk full (4) where the disk has room, its trial RUNNING."""
    (tmp_path / "space.yaml").write_text(MISBEHAVING.format(name="exits", mode=mode))
    # The driver starts a worker for every attempt, one after another, each paying a
    # worker's start (its imports: 8 s and more on a loaded 2-core machine): 3 attempts
    # in place of the 10 of MAX_ATTEMPTS (test_claims.py counts those), and a time
    # limit, there to catch a hang, that counts each.
    attempts = 3
    assert MAX_ATTEMPTS["died"] > attempts  # this test lowers the cap, as a user may
    run = sweeper("run", "space.yaml", "--workers", "1", "--results", "results", cwd=tmp_path,
                  timeout=TIMEOUT_S + 30 * attempts,
                  env={"SWEEPER_MAX_DEATHS": str(attempts)})  # fmt: skip
    assert run.returncode == 0, run.stdout + run.stderr
    assert "disk" not in run.stdout + run.stderr
    deaths = [line for line in run.stdout.splitlines() if death in line]
    assert len(deaths) == attempts  # every attempt a worker's death
    trials = trials_of(tmp_path / "results" / "exits", "exits")
    assert len(trials) == attempts and all(t.state == TrialState.FAIL for t in trials)
    assert "1/1 trials finished (1 failed)" in run.stdout


@pytest.mark.parametrize(
    ("breaks", "reason"),
    [("runtime", "RuntimeError: the fragile env broke"),
     ("exit", "its agent or env called sys.exit(0)")],
    ids=["raises", "exits"],
)  # fmt: skip
def test_a_broken_env_fails_only_the_trials_whose_env_broke(tmp_path, breaks, reason):
    """Six trials share a population; the fragile env breaks for seeds divisible by 3."""
    env = f"{{id: Fragile-v0, package: tests.misbehaving, kwargs: {{breaks: {breaks}}}}}"
    (tmp_path / "fragile.yaml").write_text(DQN.format(name="fragile", env=env, trials=6))
    run = sweeper("run", "fragile.yaml", "--workers", "1", "--results", "results", cwd=tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    trials = trials_of(tmp_path / "results" / "fragile", "fragile")
    doomed = {t.user_attrs["slot"] for t in trials if t.user_attrs["seed"] % 3 == 0}
    assert 0 < len(doomed) < 6
    for trial in trials:
        expected = TrialState.FAIL if trial.user_attrs["slot"] in doomed else TrialState.COMPLETE
        assert trial.state == expected, trial.user_attrs
    # each doomed slot: its first attempt and its one retry; the others at once
    assert len(trials) == 6 + len(doomed)
    failed = [line for line in run.stdout.splitlines() if " failed: " in line]  # re-runs too
    assert all(reason in line for line in failed), failed
    assert sum(line.startswith("[fragile] ") for line in failed) == 2 * len(doomed)


def test_neighbours_of_a_member_whose_env_broke_train_as_alone():
    env, budget = EnvSpec("Fragile-v0", package="tests.misbehaving"), Budget(max_steps=200)
    config = make_config("dqn", {"learning_starts": 20, "buffer_size": 500, "hidden_size": 16,
                                 "batch_size": 16})  # fmt: skip
    alone = [train_population([config], [seed], env, budget)[0] for seed in (1, 2)]
    errors: dict[int, Exception] = {}
    population = Population(DQNLearner(env), env, on_error=errors.__setitem__)
    for seed in (1, 3, 2):  # seed 3 breaks mid-run
        population.admit(config, seed, budget)
    results = population.run()
    assert list(errors) == [1] and "fragile env broke" in str(errors[1])
    for mine, theirs in zip((results[0], results[2]), alone, strict=True):
        assert np.array_equal(mine.scores, theirs.scores)
        assert np.array_equal(mine.losses, theirs.losses, equal_nan=True)
        assert all(np.array_equal(mine.weights[k], theirs.weights[k]) for k in mine.weights)


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["dqn", "--env", "tests.misbehaving:Fragile-v0", "--seed", "3", "--steps", "100"],
         "training failed: RuntimeError: the fragile env broke"),
        (["tests.misbehaving:MISBEHAVING", "--env", "CartPole-v1", "--set", "mode=huge_steps"],
         "training failed: tests.misbehaving:MISBEHAVING's train returned an impossible result"),
    ],
    ids=["env raises", "impossible result"],
)  # fmt: skip
def test_sweeper_train_whose_env_breaks_is_one_line(tmp_path, argv, reason):
    train = sweeper("train", *argv, "--out", "trained", cwd=tmp_path)
    assert train.returncode == 1
    errors = [line for line in train.stderr.splitlines() if "warning" not in line]
    assert len(errors) == 1 and errors[0].startswith(f"sweeper: error: {reason}"), train.stderr
    assert not (tmp_path / "trained").exists()


def test_a_trial_whose_env_fails_at_its_admission_leaves_its_neighbours_as_alone(tmp_path):
    """The env of the second of three trials admitted together fails at its first reset
    (its seed, 3, is doomed): only it fails, and the others end as they would alone."""
    env = EnvSpec("Fragile-v0", {"breaks": "reset"}, package="tests.misbehaving")
    values = {"learning_starts": 20, "buffer_size": 500, "hidden_size": 16, "batch_size": 16}

    def spec(seed: int) -> TrialSpec:  # evaluated on seed 1 alone: not a doomed one
        return TrialSpec("dqn", values, env, Budget(max_steps=200), seed, eval_seed=1,
                         eval_episodes=1)  # fmt: skip

    outcomes, failures = {}, []
    pool = TrialPool(lambda tag, outcome: outcomes.__setitem__(tag, outcome))
    for tag, seed in enumerate((1, 3, 2)):
        pool.admit(spec(seed), tmp_path / str(tag), tag=tag)
    while len(pool):
        try:
            pool.step()
        except TrialFailed as failed:
            failures += failed.failures
    assert [tag for tag, _ in failures] == [1] and "fragile env broke" in str(failures[0][1])
    for tag, seed in ((0, 1), (2, 2)):
        alone = run_trial(spec(seed), tmp_path / f"alone{seed}")
        assert outcomes[tag].objective == alone.objective and outcomes[tag].steps == 200
        assert np.array_equal(np.load(tmp_path / str(tag) / "scores.npy"),
                              np.load(tmp_path / f"alone{seed}" / "scores.npy"))  # fmt: skip
