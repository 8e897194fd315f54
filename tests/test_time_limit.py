"""A wall-clock budget (``--time-limit``, ``time_limit:``): past it no new trial is
claimed, the trials running then train to their end, the command exits with 75
while work is left, the report says so, and the same command again resumes."""

from __future__ import annotations

import optuna
import pytest
from optuna.storages import JournalStorage
from optuna.storages.journal import JournalFileBackend
from optuna.trial import TrialState

from sweeper.cli import main
from sweeper.results.folder import prepare_sweep
from sweeper.results.history import read_runs
from sweeper.run.driver import create_studies
from sweeper.run.worker import STOPPED_AT_TIME_LIMIT, WorkerJob, worker_job
from sweeper.space import load_space
from tests.test_sweep import TABULAR_SPACE

TINY = """
agent: dqn
trials: 2
seed: 3
budget: {max_steps: 300}
eval_episodes: 2
fixed: {buffer_size: 1000, batch_size: 32, learning_starts: 100, hidden_size: 16}
params:
  lr: [0.001, 0.0005]
leaderboard: {top: 0}
"""


def test_a_run_past_its_time_limit_claims_nothing_exits_75_and_resumes(
    write_space, tmp_path, capsys
):
    """A limit of a millisecond has passed before a worker can claim anything: the run
    trains nothing, says where it stopped, exits 75; its report says the run stopped
    at its time limit; the same command without the limit then runs every trial
    once."""
    space = str(write_space(TINY, "tiny"))
    results = tmp_path / "results"
    run = ["run", space, "--results", str(results), "--workers", "1"]
    assert main([*run, "--time-limit", "0.001"]) == STOPPED_AT_TIME_LIMIT
    assert "stopped at its time limit (0.001s): 0/2 search trials finished" in (
        capsys.readouterr().out
    )
    folder = results / "tiny"
    assert [r.outcome for r in read_runs(folder)] == ["stopped at its time limit (0.001s)"]
    storage = JournalStorage(JournalFileBackend(str(folder / "journal.log")))
    study = optuna.load_study(study_name="tiny", storage=storage)
    assert study.get_trials() == []
    assert main(["report", "tiny", "--results", str(results)]) == 0
    assert ("the last stopped at its time limit (0.001s): the same command again resumes it"
            in capsys.readouterr().out)  # fmt: skip

    assert main(run) == 0
    search = study.get_trials()
    assert sorted(t.user_attrs["slot"] for t in search) == [0, 1]
    assert all(t.state == TrialState.COMPLETE for t in search)
    assert [r.outcome for r in read_runs(folder)][-1] == "complete"


def test_trials_running_at_the_limit_finish_and_nothing_more_is_claimed(
    write_space, tmp_path, monkeypatch
):
    """The clock passes the limit right after the first claim (the job's deadline
    check made to say so, so the moment is exact): that trial trains to its end and
    is told, no other is claimed, `sweeper worker` exits 75; a worker without a
    limit then trains the two slots left, each once."""
    space = load_space(str(write_space(TABULAR_SPACE, "tabular")))
    results = tmp_path / "results"
    url = f"sqlite:///{tmp_path / 'sweep.db'}"
    folder, url = prepare_sweep(space, results, url)
    job = worker_job(space, folder, url)
    create_studies([job.search, job.reruns])
    study = optuna.load_study(study_name=space.name, storage=url)
    claimed = property(lambda self: len(study.get_trials(deepcopy=False)) >= 1)
    monkeypatch.setattr(WorkerJob, "past_deadline", claimed)
    args = ["worker", space.name, "--storage", url, "--results", str(results)]
    assert main([*args, "--time-limit", "1h"]) == STOPPED_AT_TIME_LIMIT
    trials = study.get_trials()
    assert [(t.user_attrs["slot"], t.state) for t in trials] == [(0, TrialState.COMPLETE)]

    monkeypatch.undo()
    assert main(args) == 0
    trials = study.get_trials()
    assert sorted(t.user_attrs["slot"] for t in trials) == [0, 1, 2]
    assert all(t.state == TrialState.COMPLETE for t in trials)


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("2 hours", "expected a duration such as 2h, 90m, 1h30m or 45s (or a number of "
                    "seconds), got '2 hours'"),
        ("0", "expected a duration above 0 and at most 366 days, got 0 s"),
        ("nan", "expected a duration such as 2h, 90m, 1h30m or 45s (or a number of "
                "seconds), got 'nan'"),
    ],
)  # fmt: skip
def test_a_bad_time_limit_is_one_line_and_exit_2(value, expected, tmp_path, capsys):
    results = tmp_path / "results"
    assert main(["run", "smoke", "--results", str(results), "--time-limit", value]) == 2
    err = capsys.readouterr().err
    assert err == f"sweeper: error: --time-limit: {expected}\n"
    assert not results.exists()
