"""Several seeds per search trial (``seeds_per_trial``): trained side by side,
pruned on their aggregate, written seed by seed, resumed after a kill."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from optuna.trial import TrialState

from agents import Budget, EnvSpec, RunResult, make_config
from agents.base import machine_memory, trial_memory
from sweeper import api
from sweeper.cli import main
from sweeper.reports.report import load_sweep, render_report
from sweeper.run.trial import TrialFailed, TrialPool, TrialSpec, _evaluate_and_write_seeds
from sweeper.space import load_space, seeding
from tests.conftest import SWEEPER, run_env
from tests.test_faults import assert_exact
from tests.test_pruning import ASHA_SPACE, run_search
from tests.test_sweep import kill_after_results, trials_of

SEEDS = 3
ASHA_SEEDS = ASHA_SPACE.replace("trials: 6", "trials: 4") + f"seeds_per_trial: {SEEDS}\n"


def seed_files(folder: Path, number: int) -> list[Path]:
    return sorted((folder / "trials" / str(number) / "seeds").iterdir(), key=lambda p: int(p.name))


def test_each_seed_has_its_files_and_the_pruner_sees_their_mean(write_space, results):
    space = load_space(str(write_space(ASHA_SEEDS, name="asha_k3")))
    folder = run_search(space, results, population=2 * SEEDS)
    trials = trials_of(folder, "asha_k3")
    assert sorted(t.user_attrs["slot"] for t in trials) == list(range(4))
    assert {t.state for t in trials} == {TrialState.PRUNED, TrialState.COMPLETE}
    for trial in trials:
        slot = trial.user_attrs["slot"]
        top = folder / "trials" / str(trial.number)
        result = json.loads((top / "result.json").read_text())
        seeds = [json.loads((f / "config.json").read_text())["seed"]
                 for f in seed_files(folder, trial.number)]  # fmt: skip
        assert seeds == list(seeding.trial_seeds(space.seed, slot, SEEDS)) == [
            s["seed"] for s in trial.user_attrs["seeds"]]  # fmt: skip
        assert len(set(seeds)) == SEEDS and seeds[0] == trial.user_attrs["seed"]
        per_seed = [json.loads((f / "result.json").read_text())
                    for f in seed_files(folder, trial.number)]  # fmt: skip
        # Every seed reached the same rungs, and the study holds their mean at each.
        rungs = [[steps for steps, _ in r["checkpoints"]] for r in per_seed]
        assert all(r == rungs[0] for r in rungs) and rungs[0] == sorted(trial.intermediate_values)
        for k, steps in enumerate(rungs[0]):
            mean = np.mean([r["checkpoints"][k][1] for r in per_seed])
            assert trial.intermediate_values[steps] == pytest.approx(mean)
        # They stopped together, pruned or at the budget, and the trial sums their steps.
        assert len({r["steps"] for r in per_seed}) == 1
        assert result["steps"] == sum(r["steps"] for r in per_seed)
        for f in seed_files(folder, trial.number):
            assert len(np.load(f / "scores.npy")) > 0 and (f / "weights.pt").exists()
        if trial.state == TrialState.COMPLETE:
            assert all(r["stop_reason"] == "max_steps" for r in per_seed)
            objectives = [r["objective"] for r in per_seed]
            assert trial.value == pytest.approx(np.mean(objectives)) == result["objective"]
            assert [s["objective"] for s in trial.user_attrs["seeds"]] == objectives
        else:
            assert all(r["stop_reason"] == "pruned" for r in per_seed)
            assert result["steps"] < SEEDS * 2000
    # The report names each seed's score beside the trial's; the API gives each seed's files.
    text = render_report(load_sweep(folder))
    assert "each the mean of 3 seeds" in text and "Seed scores" in text
    sweep = api.open_sweep("asha_k3", results)
    assert sweep.trials()["Seed scores"].str.count(", ").eq(SEEDS - 1).all()
    number = trials[0].number
    last = seed_files(folder, number)[-1]
    assert np.array_equal(sweep.curves(number, seed=SEEDS - 1)["scores"],
                          np.load(last / "scores.npy"))  # fmt: skip
    with pytest.raises(ValueError, match=f"has no seed {SEEDS}: it trained {SEEDS}"):
        sweep.curves(number, seed=SEEDS)


def test_the_first_seed_trains_what_one_seed_a_trial_trains(write_space, results):
    one = ASHA_SPACE.replace("trials: 6", "trials: 2").replace(
        "pruner: {name: successive_halving, min_resource: 500, reduction_factor: 2, "
        "eval_episodes: 1}", "pruner: none")  # fmt: skip
    alone = run_search(load_space(str(write_space(one, name="alone"))), results, population=2)
    three = one + f"seeds_per_trial: {SEEDS}\nseed_score: iqm\n"
    together = run_search(load_space(str(write_space(three, name="together"))), results,
                          population=2 * SEEDS)  # fmt: skip
    by_slot = {t.user_attrs["slot"]: t for t in trials_of(alone, "alone")}
    for trial in trials_of(together, "together"):
        single = by_slot[trial.user_attrs["slot"]]
        first = seed_files(together, trial.number)[0]
        assert np.array_equal(
            np.load(first / "scores.npy"),
            np.load(alone / "trials" / str(single.number) / "scores.npy"),
        )
        assert trial.user_attrs["seeds"][0]["objective"] == single.value
        assert trial.params == single.params


def test_a_diverged_seed_ends_its_trial_diverged_not_scored_on_the_others(tmp_path):
    def run(reason: str) -> RunResult:
        return RunResult(scores=np.zeros(3), losses=None, steps=100, stop_reason=reason,
                         wall_time_s=0.0, policy=None)  # fmt: skip

    smoke = load_space("smoke")
    spec = TrialSpec(agent="dqn", values={}, env=smoke.env, budget=smoke.budget, seed=1,
                     seeds=(1, 2, 3), eval_seed=0)  # fmt: skip
    runs = [run("max_steps"), run("diverged"), run("pruned")]
    outcome = _evaluate_and_write_seeds(spec, make_config("dqn", {}), runs, tmp_path / "t", 0.0, 3)
    assert outcome.pruned and outcome.stop_reason == "diverged" and outcome.objective is None
    assert [s["stop_reason"] for s in outcome.seeds] == ["max_steps", "diverged", "pruned"]
    assert json.loads((tmp_path / "t" / "seeds" / "1" / "result.json").read_text())[
        "stop_reason"] == "diverged"  # fmt: skip


def test_a_killed_sweep_resumes_without_losing_or_repeating_a_seed(write_space, results):
    space = ASHA_SEEDS.replace("trials: 4", "trials: 6").replace(
        "max_steps: 2000", "max_steps: 4000"
    )
    path = write_space(space.replace("pruner: {name: successive_halving, min_resource: 500, "
                                     "reduction_factor: 2, eval_episodes: 1}", "pruner: none"),
                       name="kill_k3")  # fmt: skip
    folder = results / "kill_k3"
    command = [SWEEPER, "run", str(path), "--results", str(results), "--workers", "2",
               "--side-by-side", str(SEEDS)]  # one trial a worker: they end apart  # fmt: skip
    kill_after_results(command, folder, 1)
    assert len(list(folder.glob("trials/*/result.json"))) < 6

    done = subprocess.run(command, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    trials = assert_exact(folder, "kill_k3", planned=6)
    seeds = load_space(str(path)).seed
    for trial in (t for t in trials if t.state == TrialState.COMPLETE):
        files = seed_files(folder, trial.number)
        expected = seeding.trial_seeds(seeds, trial.user_attrs["slot"], SEEDS)
        assert [json.loads((f / "config.json").read_text())["seed"] for f in files] == list(
            expected)  # fmt: skip
        assert all(json.loads((f / "result.json").read_text())["steps"] == 4000 for f in files)
    # A trial killed mid-way left no folder of its own. One killed in the moment
    # between writing its folder (whole, by a rename) and being told kept it whole,
    # every seed in it, and its retry trained the same seeds again under its own.
    by_number = {t.number: t for t in trials}
    retried = {t.user_attrs["retry_of"]: t for t in trials
               if t.state == TrialState.COMPLETE and "retry_of" in t.user_attrs}  # fmt: skip
    for top in (folder / "trials").iterdir():
        trial = by_number[int(top.name)]
        if trial.state == TrialState.COMPLETE:
            continue
        assert trial.state == TrialState.FAIL and trial.number in retried
        assert retried[trial.number].user_attrs["slot"] == trial.user_attrs["slot"]
        assert [json.loads((f / "result.json").read_text())["steps"]
                for f in seed_files(folder, trial.number)] == [4000] * SEEDS  # fmt: skip


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ("seeds_per_trial: 0", "seeds_per_trial: expected a positive integer, got 0"),
        ("seeds_per_trial: -2", "seeds_per_trial: expected a positive integer, got -2"),
        ("seeds_per_trial: 101", "seeds_per_trial: expected at most 100, got 101"),
        ("seeds_per_trial: three", "seeds_per_trial: expected an integer, got 'three'"),
        ("seeds_per_trial: 3\nseed_score: median", "seed_score: expected one of mean, iqm"),
        ("seed_score: iqm", "seed_score: iqm of one seed is its score"),
        ("seeds_per_trial: 100\nfixed: {buffer_size: BUFFER, learning_starts: 200}",
         "seeds_per_trial: 100 seeds trained side by side would need"),
    ],
)  # fmt: skip
def test_a_bad_seeds_per_trial_is_one_line_and_exit_2(setting, message, write_space, capsys):
    text = ASHA_SPACE
    if "BUFFER" in setting:  # one seed's memory fits this machine, a hundred do not
        available = machine_memory()
        if available is None:
            pytest.skip("this machine's memory is unknown")
        one = trial_memory(make_config("dqn", {"buffer_size": 1000}), 8, 4)["replay buffer"]
        buffer = int(available / 50 / (one / 1000))
        setting = setting.replace("BUFFER", str(buffer))
        text = text.replace("fixed: {buffer_size: 2000, learning_starts: 200, hidden_size: 32}\n",
                            "")  # fmt: skip
    path = write_space(text + setting + "\n", name="bad_seeds")
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert str(path) in err


@pytest.mark.parametrize("breaks", ["runtime", "reset"], ids=["mid-run", "at admission"])
def test_a_seed_whose_env_breaks_fails_its_trial_once_and_its_neighbours_go_on(tmp_path, breaks):
    """The fragile env breaks for seeds divisible by 3, mid-run or at its first reset:
    the trial of seeds (1, 3, 2) fails once, with the env's error; its other seeds
    stop; a neighbour finishes."""
    env = EnvSpec("Fragile-v0", package="tests.misbehaving", kwargs={"breaks": breaks})
    values = {"learning_starts": 20, "buffer_size": 500, "hidden_size": 16, "batch_size": 16}
    common = dict(agent="dqn", values=values, env=env, budget=Budget(max_steps=300),
                  eval_seed=1, eval_episodes=1)  # fmt: skip
    doomed = TrialSpec(**common, seed=1, seeds=(1, 3, 2))
    neighbour = TrialSpec(**common, seed=4)
    done, failed = {}, []
    pool = TrialPool(done.__setitem__)
    pool.admit(doomed, tmp_path / "doomed", tag="doomed")
    pool.admit(neighbour, tmp_path / "neighbour", tag="neighbour")
    ticks_since = None  # ticks since the trial failed
    while len(pool) or pool.failures:
        try:
            pool.step()
        except TrialFailed as error:
            failed.extend(error.failures)
            ticks_since = 0
        if ticks_since is not None:
            ticks_since += 1
            if ticks_since == 21:  # an episode's end (20 steps): its other seeds have left
                assert {run.tag for run, _ in pool.members.values()} <= {"neighbour"}
    assert [(tag, str(error)) for tag, error in failed] == [("doomed", "the fragile env broke")]
    assert list(done) == ["neighbour"] and done["neighbour"].steps == 300
    assert not (tmp_path / "doomed").exists()
