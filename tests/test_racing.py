"""Racing re-runs: the decision after a round, its replay from the re-runs' records,
and a real race (the shipped smoke_race) run straight through, killed and resumed."""

from __future__ import annotations

import math
import os
import shutil
import signal
import subprocess
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
from optuna.distributions import CategoricalDistribution
from optuna.trial import TrialState, create_trial

from sweeper.cli import main
from sweeper.results import racing
from sweeper.results.study import RERUNS
from sweeper.space import load_space, seeding
from tests.conftest import SWEEPER, run_env
from tests.test_faults import wait_for
from tests.test_sweep import trials_of

GOOD, CLOSE, FAR = [250.0, 240.0, 260.0], [245.0, 230.0, 262.0], [-200.0, -210.0, -190.0]


def test_a_racer_separated_from_the_leader_is_dropped_and_the_rest_race_on():
    step = racing.decide({1: GOOD, 2: CLOSE, 3: FAR}, [1, 2, 3], seeds=3, max_seeds=6,
                         confidence=0.95)  # fmt: skip
    assert step == racing.Step(leader=1, dropped=(3,), racing=(1, 2), stop=None)


def test_the_race_stops_when_the_leader_is_left_alone_or_at_max_seeds():
    alone = racing.decide({1: GOOD, 3: FAR}, [1, 3], seeds=3, max_seeds=6, confidence=0.95)
    assert (alone.leader, alone.racing, alone.stop) == (1, (1,), racing.SEPARATED)
    full = racing.decide({1: GOOD, 2: CLOSE}, [1, 2], seeds=6, max_seeds=6, confidence=0.95)
    assert (full.racing, full.stop) == ((1, 2), racing.MAX_SEEDS)


def test_the_leader_is_the_best_mean_whatever_its_rank_and_equal_means_go_to_the_rank():
    step = racing.decide({1: CLOSE, 2: GOOD}, [1, 2], seeds=3, max_seeds=6, confidence=0.95)
    assert step.leader == 2  # rank 2 of the search leads the re-runs
    same = racing.decide({1: GOOD, 2: GOOD[::-1]}, [1, 2], 3, 6, 0.95)
    assert same.leader == 1 and same.dropped == ()


def test_runs_without_a_score_cannot_drop_anyone():
    nan = math.nan
    step = racing.decide({1: GOOD, 2: [nan, -300.0, nan]}, [1, 2], 3, 6, 0.95)
    assert step.dropped == () and step.racing == (1, 2)  # one score: too few to separate
    empty = racing.decide({1: [nan], 2: [nan]}, [1, 2], 1, 6, 0.95)
    assert empty.leader is None and empty.stop is None


def test_a_lower_confidence_drops_sooner():
    runs = {1: [250.0, 240.0, 260.0], 2: [235.0, 225.0, 245.0]}
    assert racing.decide(runs, [1, 2], 3, 6, 0.95).dropped == ()
    assert racing.decide(runs, [1, 2], 3, 6, 0.80).dropped == (2,)


def rerun(conf: int, run: int, rnd: int, value: float | None, confirm: bool = False,
          state: TrialState = TrialState.COMPLETE) -> optuna.trial.FrozenTrial:  # fmt: skip
    attrs = {"rank": conf, "run": run, "round": rnd, **({"confirm": True} if confirm else {})}
    return create_trial(
        state=state, value=value if state == TrialState.COMPLETE else None,
        params={"x": conf}, distributions={"x": CategoricalDistribution([1, 2, 3])},
        user_attrs=attrs,
    )  # fmt: skip


def first_round(runs: dict[int, list[float]]) -> list[optuna.trial.FrozenTrial]:
    return [rerun(conf, k + 1, 1, v) for conf, values in runs.items()
            for k, v in enumerate(values)]  # fmt: skip


def test_standing_replays_the_rounds_and_says_what_is_due():
    space = load_space("smoke_race")  # seeds 3, round 3, max_seeds 6, confirm 3
    trials = first_round({1: GOOD, 2: CLOSE, 3: FAR})
    now = racing.standing(trials, space)
    assert now.stop is None and now.dropped_in == {3: 1}
    assert [(d.conf, d.run, d.round) for d in now.due] == [
        (1, 4, 2), (1, 5, 2), (1, 6, 2), (2, 4, 2), (2, 5, 2), (2, 6, 2)]  # fmt: skip
    # While a round runs, nothing is due; the round before is still decided.
    busy = [*trials, rerun(1, 4, 2, None, state=TrialState.RUNNING)]
    assert racing.standing(busy, space).due == () and racing.standing(busy, space).stop is None
    # Round 2 ends tied at max_seeds: the leader and rank 2 are confirmed, 3 seeds each.
    second = trials + [rerun(c, r, 2, v) for c in (1, 2) for r, v in zip((4, 5, 6), GOOD,
                                                                         strict=True)]  # fmt: skip
    now = racing.standing(second, space)
    assert now.stop == racing.MAX_SEEDS and now.seeds == {1: 6, 2: 6, 3: 3}
    assert [(d.conf, d.run, d.confirm) for d in now.due] == [
        (1, 7, True),
        (1, 8, True),
        (1, 9, True),
        (2, 7, True),
        (2, 8, True),
        (2, 9, True),
    ]
    confirmed = second + [rerun(d.conf, d.run, 3, 240.0, confirm=True) for d in now.due]
    done = racing.standing(confirmed, space)
    assert done.over and done.stop == racing.MAX_SEEDS and done.confirmed == (1, 2)
    assert [racing.status(c, done) for c in (1, 2, 3)] == [
        "leader", "tied at the end", "dropped after round 1"]  # fmt: skip


def test_a_failed_run_and_its_retry_count_once():
    space = load_space("smoke_race")
    trials = first_round({1: GOOD, 2: FAR})
    trials[0] = rerun(1, 1, 1, None, state=TrialState.FAIL)
    trials.append(rerun(1, 1, 1, 250.0))  # its retry: the same (rank, run)
    assert racing.ranking_scores(trials)[1] == [250.0, 240.0, 260.0]
    assert racing.standing(trials, space).stop == racing.SEPARATED


@pytest.fixture(scope="module")
def race(tmp_path_factory) -> Path:
    results = tmp_path_factory.mktemp("race") / "results"
    assert main(["run", "smoke_race", "--results", str(results), "--workers", "2"]) == 0
    return results / "smoke_race"


def ranking_runs(folder: Path) -> list[optuna.trial.FrozenTrial]:
    return [t for t in trials_of(folder, "smoke_race", RERUNS) if t.state == TrialState.COMPLETE]


def test_a_race_drops_some_early_gives_others_more_and_confirms_the_winner(race, capsys):
    space = load_space("smoke_race")
    board = pd.read_csv(race / "leaderboard.csv")
    assert board["Runs"].min() == space.leaderboard_seeds  # stopped after the first seeds
    assert board["Runs"].max() > space.leaderboard_seeds  # raced on
    assert board["Race"].iloc[0] == "leader"
    early = board[board["Runs"] == space.leaderboard_seeds]
    assert early["Race"].str.startswith("dropped after round 1").all()
    # The leader and whatever is tied with it, and nothing else, got 3 fresh seeds.
    confirmed = board[board["Confirm runs"] > 0]
    assert set(confirmed["Race"]) <= {"leader", "tied at the end"}
    assert (confirmed["Confirm runs"] == space.leaderboard_confirm).all()
    finished = ranking_runs(race)
    search = {t.number: t for t in trials_of(race, "smoke_race")}
    for trial in finished:  # seeds from the configuration's slot and the run alone
        slot = search[trial.user_attrs["source_trial"]].user_attrs["slot"]
        assert trial.user_attrs["seed"] == seeding.rerun_seed(space.seed, slot,
                                                              trial.user_attrs["run"])  # fmt: skip
    keys = [(t.user_attrs["rank"], t.user_attrs["run"]) for t in finished]
    assert len(keys) == len(set(keys))  # each once
    confirmations = [t for t in finished if t.user_attrs.get("confirm")]
    assert min(t.user_attrs["run"] for t in confirmations) == space.ranking_seeds + 1
    for _, row in confirmed.iterrows():
        scores = [t.value for t in confirmations if t.user_attrs["rank"] == row["Conf."]]
        assert row["Confirm"] == pytest.approx(np.mean(scores))
    assert main(["report", "smoke_race", "--results", str(race.parent)]) == 0
    out = " ".join(capsys.readouterr().out.split())  # the words, whatever their wrapping
    assert "Race: stopped: " in out and "ranking runs of the 24 that 6 seeds for each" in out
    assert "selected as the best of 4, so biased upward" in out and "confirmed" in out
    assert f"{int(board['Runs'].sum())} ranking runs" in out


def test_a_killed_race_resumes_each_run_once_and_ends(tmp_path):
    # The shipped race with 40 episodes per evaluation: a run of round 2 takes about
    # a second, so the kill mostly lands while round 2 trains (7 times in 7 alone, but
    # once in a whole suite's load not). Where it lands just as the last run that was
    # training ends, nothing is left running: the sweep is then started afresh and
    # killed again, as the test is of the runs a kill cuts.
    text = (Path(__file__).parent.parent / "search_spaces" / "smoke_race.yaml").read_text()
    path = tmp_path / "smoke_race.yaml"
    path.write_text(text.replace("\neval_episodes: 3\n", "\neval_episodes: 40\n"))
    results = tmp_path / "results"
    folder = results / "smoke_race"
    command = [SWEEPER, "run", str(path), "--results", str(results), "--workers", "2",
               "--side-by-side", "1"]  # fmt: skip

    def round_two_runs() -> bool:
        if not (folder / "journal.log").exists():
            return False
        try:
            trials = trials_of(folder, "smoke_race", RERUNS)
        except KeyError:  # the study is not recorded yet
            return False
        return any(t.user_attrs.get("round") == 2 and t.state == TrialState.RUNNING
                   for t in trials)  # fmt: skip

    for _ in range(5):
        shutil.rmtree(results, ignore_errors=True)
        process = subprocess.Popen(command, env=run_env(), start_new_session=True, text=True,
                                   stdout=subprocess.PIPE, stderr=subprocess.STDOUT)  # fmt: skip
        wait_for(round_two_runs, process, timeout=180)
        os.killpg(process.pid, signal.SIGKILL)  # driver and workers at once: a power cut
        process.communicate(timeout=30)
        cut = trials_of(folder, "smoke_race", RERUNS)
        if any(t.state == TrialState.RUNNING for t in cut):
            break
    else:
        pytest.fail("five kills in a row landed where no run was training")
    assert not racing.standing(cut, load_space(str(path))).over  # cut mid-race
    done = subprocess.run(command, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "recovered" in done.stdout  # the runs the kill left running, queued again
    trials = trials_of(folder, "smoke_race", RERUNS)
    assert not [t for t in trials if t.state in (TrialState.RUNNING, TrialState.WAITING)]
    now = racing.standing(trials, load_space(str(path)))
    assert now.over and now.rounds == 2 and now.confirmed
    finished = ranking_runs(folder)
    keys = [(t.user_attrs["rank"], t.user_attrs["run"]) for t in finished]
    assert len(keys) == len(set(keys))  # none twice
    expected = [(c, r) for c, n in now.seeds.items() for r in range(1, n + 1)]
    expected += [(c, 6 + k) for c in now.confirmed for k in (1, 2, 3)]
    assert sorted(keys) == sorted(expected)  # none lost: every run of every round, once
    board = pd.read_csv(folder / "leaderboard.csv")
    assert board["Runs"].sum() == sum(now.seeds.values())
