"""Multi-objective sweeps (``objectives:``): each trial's measures, their Pareto
front, NSGA-II drawing on them through a view of the one-score study, the front
as the leaderboard's configurations, its table and plot; exactly once through a
kill."""

from __future__ import annotations

import subprocess
from types import SimpleNamespace

import numpy as np
import optuna
import pandas as pd
import pytest
from optuna.distributions import FloatDistribution
from optuna.trial import TrialState, create_trial

from agents import EnvSpec
from agents.base import RunResult
from agents.validation import ConfigError
from sweeper import api
from sweeper.cli import main
from sweeper.results import pareto
from sweeper.results.leaderboard import OBJECTIVE_RUNS, _objective_means
from sweeper.results.study import read_storage
from sweeper.space import _objectives as space_objectives
from tests.conftest import SWEEPER, run_env
from tests.test_faults import assert_exact
from tests.test_sweep import kill_after_results, trials_of

TWO = (("eval", "maximize"), ("steps_to_threshold", "minimize"))


def finished(number: int, score: float, objectives: list | None) -> optuna.trial.FrozenTrial:
    trial = create_trial(value=score, params={"x": float(number)},
                         distributions={"x": FloatDistribution(0, 100)},
                         user_attrs={"objectives": objectives} if objectives else {})  # fmt: skip
    trial.number = number
    return trial


def test_the_front_is_what_no_trial_beats_on_every_objective():
    """eval up, steps down; never reaching the threshold is the worst there is; a
    pruned trial (no objectives) is on no front; a tie on every objective keeps both."""
    trials = [
        finished(0, 250.0, [250.0, 400_000]),  # best score
        finished(1, 200.0, [200.0, 150_000]),  # fastest
        finished(2, 190.0, [190.0, 300_000]),  # beaten by 1 on both
        finished(3, 260.0, [260.0, None]),  # best score, never reached: still on the front
        finished(4, 100.0, [100.0, None]),  # beaten by 3
        finished(5, 999.0, None),  # pruned: no objectives
        finished(6, 200.0, [200.0, 150_000]),  # the same as 1
    ]
    assert [t.number for t in pareto.front(trials, TWO)] == [0, 1, 3, 6]


def test_the_leaderboard_says_how_many_runs_reached_the_threshold():
    """steps_to_threshold's mean is over the runs that reached the threshold, and the
    count beside it says how many did; a row whose runs are not yet in has neither."""
    frame = pd.DataFrame({OBJECTIVE_RUNS: [
        [[250.0, 400_000], [240.0, None], [230.0, 200_000], [220.0, None], [210.0, None]],
        [[190.0, None], [180.0, None]],
        None,
    ]})  # fmt: skip
    columns = _objective_means(frame, SimpleNamespace(objectives=TWO))
    assert columns == ["eval mean", "steps_to_threshold mean", "steps_to_threshold reached"]
    assert list(frame["eval mean"])[:2] == [230.0, 185.0]
    assert frame["steps_to_threshold mean"][0] == 300_000  # of the 2 that got there
    assert np.isnan(frame["steps_to_threshold mean"][1])
    assert list(frame["steps_to_threshold reached"]) == [2, 0, 0]
    assert np.isnan(frame["eval mean"][2]) and np.isnan(frame["steps_to_threshold mean"][2])


def test_nsga2_picks_its_parents_by_the_objectives_not_by_the_score():
    """The view gives NSGA-II each trial's objective vector: generation 1's parents are
    generation 0's front (A and B), though the study's values (the score) rank C and
    D first."""
    study = optuna.create_study(direction="maximize")
    vectors = {"A": [10.0, 5.0], "B": [5.0, 10.0], "C": [1.0, 1.0], "D": [2.0, 0.0]}
    scores = {"A": 1.0, "B": 2.0, "C": 100.0, "D": 90.0}
    for name, vector in vectors.items():
        trial = create_trial(value=scores[name], params={"x": 1.0},
                             distributions={"x": FloatDistribution(0, 2)},
                             user_attrs={"objectives": vector, "name": name},
                             system_attrs={"NSGAIISampler:generation": 0})  # fmt: skip
        study.add_trial(trial)
    objectives = (("a", "maximize"), ("b", "maximize"))
    sampler = optuna.samplers.NSGAIISampler(population_size=2, seed=0)
    view = pareto.ObjectivesView(study, objectives)
    parents = sampler.get_parent_population(view, 1)
    assert sorted(t.user_attrs["name"] for t in parents) == ["A", "B"]
    assert [t.values for t in view.get_trials() if t.user_attrs["name"] == "A"] == [[10.0, 5.0]]


def test_steps_to_threshold_is_where_the_moving_average_first_gets_there():
    """The end of the first episode whose last 100 returns average the threshold."""
    scores = np.array([0.0] * 100 + [200.0] * 150)
    ends = np.arange(1, 251) * 10
    result = RunResult(scores=scores, losses=None, steps=2500, stop_reason="budget",
                       wall_time_s=0.0, policy=None, episode_steps=ends)  # fmt: skip
    # the mean of episodes 101..200 is 200 first at episode 200, which ends at step 2000
    assert result.steps_to(200.0) == 2000
    assert result.steps_to(200.1) is None
    short = RunResult(scores=scores[:99] + 500, losses=None, steps=990, stop_reason="budget",
                      wall_time_s=0.0, policy=None, episode_steps=ends[:99])  # fmt: skip
    assert short.steps_to(200.0) is None  # never a whole window


def test_steps_to_threshold_needs_the_envs_threshold():
    with pytest.raises(ConfigError, match="Blackjack-v1 has no solved threshold"):
        space_objectives({"eval": "maximize", "steps_to_threshold": "minimize"},
                         EnvSpec(id="Blackjack-v1"))  # fmt: skip


SPACE = """\
agent: dqn
sampler: {name: nsga2, population_size: 2}
trials: 6
seed: 5
budget: {max_steps: 600}
eval_episodes: 2
seeds_per_trial: 2
fixed: {buffer_size: 1000, batch_size: 32, learning_starts: 100, hidden_size: 16}
params:
  lr: {low: 0.0001, high: 0.01, log: true}
  gamma: {low: 0.9, high: 0.999}
objectives: {eval: maximize, seed_std: minimize, steps_to_threshold: minimize}
leaderboard: {top: 2, seeds: 1}
"""


def test_a_multi_objective_sweep_through_a_kill(write_space, results, capsys):
    """NSGA-II over two seeds a trial: killed mid-sweep and run again, every slot is
    trained once; each trial measured every objective (600 steps never reach 200:
    never); generations after the first were bred; the report's Pareto table and
    pareto.png show the front, whose configurations (by score, top 2) are the
    leaderboard's."""
    path = write_space(SPACE, name="front")
    folder = results / "front"
    command = [SWEEPER, "run", str(path), "--results", str(results), "--workers", "1",
               "--side-by-side", "2"]  # fmt: skip
    kill_after_results(command, folder, 2)
    done = subprocess.run(command, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    trials = assert_exact(folder, "front", planned=6)
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    for trial in complete:
        score, spread, steps = trial.user_attrs["objectives"]
        seeds = [s["objective"] for s in trial.user_attrs["seeds"]]
        assert score == trial.value == pytest.approx(np.mean(seeds))
        assert spread == pytest.approx(np.std(seeds, ddof=1))
        assert steps is None
    generations = {t.system_attrs["NSGAIISampler:generation"] for t in complete}
    assert max(generations) >= 1

    study = optuna.load_study(study_name="front", storage=read_storage(None, folder))
    objectives = (("eval", "maximize"), ("seed_std", "minimize"),
                  ("steps_to_threshold", "minimize"))  # fmt: skip
    on_front = pareto.front(study.get_trials(), objectives)
    leaders = sorted(on_front, key=lambda t: (-t.value, t.user_attrs["slot"]))[:2]
    reruns = trials_of(folder, "front", "reruns")
    assert sorted({t.user_attrs["source_trial"] for t in reruns}) == sorted(
        t.number for t in leaders
    )
    assert main(["report", "front", "--results", str(results)]) == 0
    out = capsys.readouterr().out
    assert (f"Pareto front of eval (maximize), seed_std (minimize), steps_to_threshold "
            f"(minimize): {len(on_front)} of the 6 finished search trials") in out  # fmt: skip
    assert "never" in out
    assert "seed_std mean" in out  # the leaderboard's column
    assert (folder / "plots" / "pareto.png").stat().st_size > 0
    sweep = api.open_sweep("front", results)
    table = sweep.front()
    assert sorted(table["#"]) == sorted(t.number for t in on_front)
    board = sweep.leaderboard()  # no run reached 200: no steps mean, and it says of how many
    assert list(board["steps_to_threshold reached"]) == [0] * len(board)
    assert board["steps_to_threshold mean"].isna().all()
    assert main(["report", "front", "--results", str(results), "--html"]) == 0
    page = (folder / "report.html").read_text()
    pareto_rows = page[page.index('<table id="pareto">') :].split("</table>")[0]
    assert pareto_rows.count('<tr class="row') == len(on_front)
