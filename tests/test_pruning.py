"""Multi-fidelity pruning in env steps, and trials admitted into running populations."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import optuna
import pytest
from optuna.trial import TrialState

from sweeper.reports.plots import plot_sweep
from sweeper.reports.report import load_sweep, status_line
from sweeper.results.folder import prepare_sweep
from sweeper.results.standing import standing
from sweeper.results.study import RERUNS, SEARCH, make_pruner
from sweeper.run.driver import create_studies
from sweeper.run.phases import Phase
from sweeper.run.progress import LiveStatus
from sweeper.run.worker import Heartbeat, WorkerJob, work_phase
from sweeper.space import load_space
from tests.test_faults import start, wait_for, workers_of
from tests.test_sweep import trials_of, trials_so_far
from tests.test_ux import check_png

ASHA_SPACE = """\
agent: dqn
sampler: random
trials: 6
seed: 5
budget: {max_steps: 2000}
eval_episodes: 2
fixed: {buffer_size: 2000, learning_starts: 200, hidden_size: 32}
params:
  lr: [0.01, 0.001, 0.0001]
  gamma: [0.99, 0.9]
pruner: {name: successive_halving, min_resource: 500, reduction_factor: 2, eval_episodes: 1}
leaderboard: {top: 0}
"""


def run_search(space, results: Path, population: int) -> Path:
    """The search phase of ``space`` by one worker in this process."""
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    heartbeat = Heartbeat()
    try:
        job = WorkerJob(search, reruns, side_by_side=population)
        work_phase(search, job, heartbeat, LiveStatus(folder, "test"), quota=None)
    finally:
        heartbeat.stop()
    return folder


def test_pruned_trials_leave_at_their_rung_and_their_files_say_so(write_space, results):
    space = load_space(str(write_space(ASHA_SPACE, name="asha")))
    assert space.pruner.checkpoints(2000) == (500, 1000)
    folder = run_search(space, results, population=3)
    trials = trials_of(folder, "asha")
    assert sorted(t.user_attrs["slot"] for t in trials) == list(range(6))  # the plan is the plan
    pruned = [t for t in trials if t.state == TrialState.PRUNED]
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    assert pruned and complete and len(pruned) + len(complete) == 6
    for trial in trials:
        files = folder / "trials" / str(trial.number)
        result = json.loads((files / "result.json").read_text())
        record = json.loads((files / "config.json").read_text())
        assert record["checkpoints"]["steps"] == [500, 1000]
        # Every rung it reached is in its result and in the study, at the same steps.
        rungs = [int(steps) for steps, _ in result["checkpoints"]]
        assert rungs == sorted(trial.intermediate_values)
        assert [score for _, score in result["checkpoints"]] == [
            trial.intermediate_values[s] for s in rungs
        ]
        scores = np.load(files / "scores.npy")
        assert len(scores) == result["episodes"] > 0 and (files / "weights.pt").exists()
        if trial.state == TrialState.PRUNED:
            # It left at the rung where it was stopped: no step more, no final evaluation.
            assert result["stop_reason"] == "pruned" and result["steps"] == rungs[-1]
            assert trial.user_attrs["steps"] == rungs[-1]
            assert np.load(files / "eval.npy").size == 0 and result["objective"] is None
        else:
            assert result["steps"] == 2000 and rungs == [500, 1000]
    view = load_sweep(folder)
    line = status_line(view)
    counts = {}
    for trial in pruned:
        counts[trial.user_attrs["steps"]] = counts.get(trial.user_attrs["steps"], 0) + 1
    for steps, n in counts.items():
        assert f"{n} at {steps:,} steps" in line
    plots = plot_sweep(view)
    assert "checkpoints.png" not in plots.skipped
    check_png(folder / "plots" / "checkpoints.png")


def test_a_worker_admits_trials_into_its_running_population(write_space, results):
    space = load_space(str(write_space(ASHA_SPACE, name="refill")))
    folder = run_search(space, results, population=3)
    trials = sorted(trials_of(folder, "refill"), key=lambda t: t.datetime_start)
    first, later = trials[:3], trials[3:]
    # The first three started together; each later one joined while another was
    # still training (a pruned trial's place was taken at once), and never more
    # than three trained at a time.
    for trial in later:
        training = [t for t in trials if t.datetime_start < trial.datetime_start
                    and t.datetime_complete > trial.datetime_start]  # fmt: skip
        assert 1 <= len(training) <= 2
    assert any(t.datetime_complete > later[0].datetime_start for t in first)
    populations = {t.number: t.user_attrs["side_by_side"] for t in trials}
    assert max(populations.values()) == 3


def test_a_killed_worker_loses_none_of_its_late_admitted_trials(write_space, results):
    text = ASHA_SPACE.replace("trials: 6", "trials: 8").replace(
        "max_steps: 2000", "max_steps: 6000"
    )
    path = write_space(text, name="late")
    folder = results / "late"
    process = start(path, results, "--side-by-side", "3")

    def late_trial():
        """A running trial admitted after another of its worker's running ones."""
        running = [t for t in trials_so_far(folder, "late")
                   if t.state == TrialState.RUNNING and t.user_attrs.get("claimed")]  # fmt: skip
        for trial in running:
            worker = trial.user_attrs["worker"]
            older = [t for t in running if t.user_attrs["worker"] == worker
                     and t.datetime_start < trial.datetime_start]  # fmt: skip
            pid = int(worker.rsplit(":", 1)[1])
            if older and pid in workers_of(process.pid):
                return trial, pid
        return None

    wait_for(lambda: late_trial() is not None, process, timeout=240)
    victim_trial, victim = late_trial()
    os.kill(victim, signal.SIGKILL)
    out, _ = process.communicate(timeout=400)
    assert process.returncode == 0, out
    assert "died (exit code -9)" in out
    trials = trials_of(folder, "late")
    finished = [t for t in trials if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    assert sorted(t.user_attrs["slot"] for t in finished) == list(range(8))  # each slot once
    assert not [t for t in trials if t.state in (TrialState.RUNNING, TrialState.WAITING)]
    retry = [t for t in finished if t.user_attrs.get("retry_of") == victim_trial.number]
    assert len(retry) == 1 and retry[0].params == victim_trial.params
    assert retry[0].user_attrs["seed"] == victim_trial.user_attrs["seed"]
    assert retry[0].user_attrs["side_by_side"] == 1  # a retry trains alone


def test_a_pruned_sweep_counts_its_progress_in_env_steps(write_space):
    space = load_space(str(write_space(ASHA_SPACE, name="units")))
    # Rungs at 500 and 1000 of 2000, halving: 500 + 500 / 2 + 1000 / 4 steps a trial.
    unit = space.pruner.expected_steps(2000)
    assert unit == 1000.0
    study = optuna.create_study(direction="maximize")
    for steps, state in ((500, TrialState.PRUNED), (1000, TrialState.PRUNED),
                         (2000, TrialState.COMPLETE)):  # fmt: skip
        study.add_trial(optuna.trial.create_trial(
            state=state, value=None if state == TrialState.PRUNED else 1.0,
            user_attrs={"steps": steps}, intermediate_values={500: 0.0}))  # fmt: skip
    live = [{"phase": SEARCH, "trials": [{"number": 3, "steps": 500, "max_steps": 2000}]}]
    s = standing(SEARCH, 6, study.get_trials(), live, unit_steps=unit)
    # 3500 steps finished + 500 running, of the 6000 that six trials spend on average.
    assert s.done_units == pytest.approx(4.0) and s.pruned == 2
    assert standing(SEARCH, 6, study.get_trials(), live).done_units == pytest.approx(3.25)


def test_a_bootstrap_count_below_the_trials_still_promotes_the_last_best(write_space):
    # The space refuses bootstrap_count >= trials (tests/bad_spaces): at trials - 1,
    # the last of three trials to reach the rung, the best, still goes on.
    text = ASHA_SPACE.replace("trials: 6", "trials: 3").replace(
        "eval_episodes: 1}", "eval_episodes: 1, bootstrap_count: 2}")  # fmt: skip
    space = load_space(str(write_space(text, name="bootstrap")))
    study = optuna.create_study(direction="maximize", pruner=make_pruner(space.pruner))
    pruned = []
    for score in (0.0, 1.0, 2.0):
        trial = study.ask()
        trial.report(score, 500)
        pruned.append(trial.should_prune())
        if pruned[-1]:
            study.tell(trial, state=TrialState.PRUNED)
        else:
            study.tell(trial, score)
    assert pruned == [True, True, False]


def test_every_hyperband_bracket_decides_at_a_checkpoint(write_space):
    text = ASHA_SPACE.replace(
        "{name: successive_halving, min_resource: 500, reduction_factor: 2, eval_episodes: 1}",
        "{name: hyperband, min_resource: 250, reduction_factor: 2}",
    )
    space = load_space(str(write_space(text, name="hyperband")))
    checkpoints = space.pruner.checkpoints(2000)
    assert checkpoints == (250, 500, 1000)
    assert space.pruner.settings["max_resource"] == 2000  # the budget's, by default
    study = optuna.create_study(direction="maximize", pruner=make_pruner(space.pruner))
    rng = np.random.default_rng(0)
    stopped_at = []
    for _ in range(60):
        trial = study.ask()
        for steps in checkpoints:
            trial.report(float(rng.normal()), steps)
            if trial.should_prune():
                stopped_at.append(steps)
                study.tell(trial, state=TrialState.PRUNED)
                break
        else:
            study.tell(trial, float(rng.normal()))
    # Trials of several brackets were stopped, each at one of the rungs it reported.
    assert len(set(stopped_at)) >= 2 and set(stopped_at) <= set(checkpoints)
    assert sum(t.state == TrialState.COMPLETE for t in study.trials) > 0
