"""Optuna's CMA-ES, Gaussian-process and quasi-Monte Carlo samplers run a sweep
to its end, drawing inside the space, and a second run resumes it."""

from __future__ import annotations

import optuna
import pytest
from optuna.trial import TrialState

from sweeper.cli import main
from sweeper.results.study import read_storage
from tests.test_sweep import trials_of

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
    ("name", "sampler"), [("cmaes", "{name: cmaes, popsize: 2}"), ("gp", "gp"), ("qmc", "qmc")]
)
def test_each_sampler_draws_inside_the_space_and_resumes(name, sampler, write_space, results,
                                                         capsys):  # fmt: skip
    path = write_space(SPACE.format(sampler=sampler), name=name)
    argv = ["run", str(path), "--results", str(results), "--workers", "2"]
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
    if name == "qmc":  # the sweep's one scrambled sequence, read in order
        attrs = study._storage.get_study_system_attrs(study._study_id)
        assert any(key.startswith("qmc:") for key in attrs)
    capsys.readouterr()
    assert main(argv) == 0  # resumed: nothing left to do, nothing run twice
    assert "4/4 trials finished" in capsys.readouterr().out
    assert len(trials_of(folder, name)) == 4
