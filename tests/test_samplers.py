"""Optuna's CMA-ES, Gaussian-process and quasi-Monte Carlo samplers run a sweep
to its end, drawing inside the space, and a second run resumes it; warm starts
(``enqueue:``) take the first slots exactly once."""

from __future__ import annotations

import subprocess

import optuna
import pytest
from optuna.trial import TrialState

from sweeper.cli import main
from sweeper.results.study import read_storage
from sweeper.run.phases import draw
from sweeper.space import load_space, seeding
from tests.conftest import SWEEPER, run_env
from tests.test_faults import assert_exact
from tests.test_sweep import kill_after_results, trials_of

SPACE = """\
agent: dqn
sampler: {sampler}
trials: 4
seed: 3
budget: {{max_steps: 400}}
eval_episodes: 2
fixed: {{buffer_size: 1000, learning_starts: 100, hidden_size: 16}}
params:
  lr: {{low: 0.0001, high: 0.01, log: true}}
  gamma: {{low: 0.9, high: 0.999}}
  batch_size: {{low: 16, high: 64}}
leaderboard: {{top: 0}}
"""


@pytest.mark.parametrize(
    ("name", "sampler"),
    [("cmaes", "{name: cmaes, popsize: 2}"), ("gp", "{name: gp, n_startup_trials: 2}"),
     ("qmc", "qmc")],
)  # fmt: skip
def test_each_sampler_draws_inside_the_space_and_resumes(name, sampler, write_space, results,
                                                         capsys):  # fmt: skip
    path = write_space(SPACE.format(sampler=sampler), name=name)
    # one trial at a time: each is drawn knowing every one before it
    argv = ["run", str(path), "--results", str(results), "--workers", "1", "--side-by-side", "1"]
    assert main(argv) == 0
    folder = results / name
    trials = trials_of(folder, name)
    assert sorted(t.user_attrs["slot"] for t in trials) == [0, 1, 2, 3]
    assert all(t.state == TrialState.COMPLETE for t in trials)
    for trial in trials:
        assert 1e-4 <= trial.params["lr"] <= 1e-2 and 0.9 <= trial.params["gamma"] <= 0.999
        assert (
            isinstance(trial.params["batch_size"], int) and 16 <= trial.params["batch_size"] <= 64
        )
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 4
    study = optuna.load_study(study_name=name, storage=read_storage(None, folder))
    if name == "cmaes":  # past its first (random) trial, CMA-ES itself drew them
        assert any(key.startswith("cma:") for t in trials for key in t.system_attrs)
    if name == "gp":  # past its 2 random trials, not what the random sampler draws there
        space = load_space(str(path))
        for trial in trials:
            random = draw(space, seeding.sampler_seed(space.seed, trial.user_attrs["slot"]))
            assert (trial.params == random) == (trial.user_attrs["slot"] < 2)
    if name == "qmc":  # the sweep's one scrambled sequence, read in order
        attrs = study._storage.get_study_system_attrs(study._study_id)
        assert any(key.startswith("qmc:") for key in attrs)
    capsys.readouterr()
    assert main(argv) == 0  # resumed: nothing left to do, nothing run twice
    assert "4/4 trials finished" in capsys.readouterr().out
    assert len(trials_of(folder, name)) == 4


ENQUEUED = SPACE.format(sampler="tpe").replace("trials: 4", "trials: 6").replace(
    "max_steps: 400", "max_steps: 3000") + (
    "enqueue:\n  - {lr: 0.0005, gamma: 0.99, batch_size: 32}\n  - {lr: 0.002}\n")  # fmt: skip


def test_enqueued_configurations_take_the_first_slots_once_through_a_kill(write_space, results):
    """A warm start: slot 0 trains the first configuration whole, slot 1 the second's
    lr with TPE's draws for the rest; killed mid-sweep and run again, each slot is
    trained exactly once, the retries with their slot's values."""
    path = write_space(ENQUEUED, name="warm")
    folder = results / "warm"
    command = [SWEEPER, "run", str(path), "--results", str(results), "--workers", "2",
               "--side-by-side", "1"]  # fmt: skip
    kill_after_results(command, folder, 1)
    done = subprocess.run(command, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    trials = assert_exact(folder, "warm", planned=6)
    complete = {t.user_attrs["slot"]: t for t in trials if t.state == TrialState.COMPLETE}
    assert complete[0].params == {"lr": 0.0005, "gamma": 0.99, "batch_size": 32}
    assert complete[1].params["lr"] == 0.002
    for trial in trials:  # a killed trial's retry kept its slot's values
        if "retry_of" in trial.user_attrs:
            first = next(t for t in trials if t.number == trial.user_attrs["retry_of"])
            assert trial.params == first.params
