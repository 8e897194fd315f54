"""End to end: a 2-worker smoke sweep, its artifacts and leaderboard, resume, determinism."""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import optuna
import pandas as pd
import pytest
from optuna.trial import TrialState
from scipy import stats

from agents import EnvSpec, make_config
from agents.dqn import policy_from_weights
from agents.evaluation import evaluate
from sweeper.cli import main
from sweeper.reports.report import load_sweep, render_report
from sweeper.results.artifacts import load_weights
from sweeper.results.folder import prepare_sweep
from sweeper.results.history import format_duration, read_runs
from sweeper.results.locks import driver_lock
from sweeper.results.study import RERUNS, SEARCH, open_storage, study_name
from sweeper.run.driver import create_studies, reruns_ahead
from sweeper.run.phases import Phase
from sweeper.run.progress import LiveStatus
from sweeper.run.worker import (
    DEFAULT_SIDE_BY_SIDE,
    Heartbeat,
    WorkerJob,
    work_phase,
    worker_job,
)
from sweeper.space import load_space
from tests.conftest import SWEEPER, run_env

TRIAL_FILES = {"scores.npy", "losses.npy", "eval.npy", "config.json", "result.json", "weights.pt"}


def trials_of(folder: Path, name: str, phase: str = SEARCH) -> list[optuna.trial.FrozenTrial]:
    study = optuna.load_study(
        study_name=study_name(name, phase), storage=open_storage(None, folder)
    )
    return study.get_trials()


def trials_so_far(folder: Path, name: str) -> list[optuna.trial.FrozenTrial]:
    """The search trials of a sweep being made right now, for tests that poll it:
    none while its journal or its study is not there yet (a run creates the
    journal file, then records the study in it)."""
    if not (folder / "journal.log").exists():
        return []
    try:
        return trials_of(folder, name)
    except KeyError:  # Optuna's "Record does not exist": the study is not recorded yet
        return []


def test_smoke_sweep_writes_every_artifact(smoke):
    space = load_space("smoke")
    search = trials_of(smoke, "smoke")
    assert len(search) == space.trials == 4
    assert all(t.state == TrialState.COMPLETE for t in search)
    for trial in search:
        folder = smoke / "trials" / str(trial.number)
        assert {p.name for p in folder.iterdir()} == TRIAL_FILES
        scores, losses = np.load(folder / "scores.npy"), np.load(folder / "losses.npy")
        returns = np.load(folder / "eval.npy")
        record = json.loads((folder / "config.json").read_text())
        result = json.loads((folder / "result.json").read_text())
        assert len(scores) == len(losses) == result["episodes"] > 0
        assert result["steps"] == space.budget.max_steps
        assert len(returns) == space.eval_episodes
        assert trial.value == pytest.approx(returns.mean()) == pytest.approx(result["objective"])
        assert record["seed"] == trial.user_attrs["seed"]
        assert record["params"] == trial.params
        assert record["config"]["buffer_size"] == space.fixed["buffer_size"]
        # The saved weights are the trained policy: reloading them replays eval.npy.
        config = make_config("dqn", record["config"])
        policy = policy_from_weights(config, load_weights(folder / "weights.pt"), 8, 4)
        env = EnvSpec(**record["env"])
        replayed = evaluate(policy, env, record["eval_episodes"], record["eval_seed"])
        assert np.allclose(replayed, returns)
    assert not list(smoke.glob("**/*.tmp"))  # nothing half-written left behind


def test_smoke_sweep_leaderboard_reruns_the_top_configs(smoke):
    space = load_space("smoke")
    reruns = trials_of(smoke, "smoke", RERUNS)
    assert len(reruns) == space.reruns == 4
    assert all(t.state == TrialState.COMPLETE for t in reruns)
    # The two workers share the re-runs: neither trains more than its half at once.
    assert max(t.user_attrs["side_by_side"] for t in reruns) == 2
    # Queued run by run, so each worker's half mixes the configurations.
    queued = [
        (t.user_attrs["rank"], t.user_attrs["run"]) for t in sorted(reruns, key=lambda t: t.number)
    ]
    assert queued == [(1, 1), (2, 1), (1, 2), (2, 2)]
    search = {t.number: t for t in trials_of(smoke, "smoke")}
    for run in reruns:
        source = search[run.user_attrs["source_trial"]]
        assert run.params == source.params
        assert run.user_attrs["seed"] != source.user_attrs["seed"]  # fresh seeds
        assert (smoke / "reruns" / str(run.number) / "scores.npy").exists()
    board = pd.read_csv(smoke / "leaderboard.csv")
    assert list(board.columns) == [
        "Rank",
        "Conf.",
        "Search trial",
        "lr",
        "gamma",
        "batch_size",
        "Search",
        "Run 1",
        "Run 2",
        "Runs",
        "Average",
        "Std",
        "IQM",
        "CI low",
        "CI high",
        "Solved",
        "Solved rate",
        "Solved low",
        "Solved high",
        "P(1st better)",
        "vs 1st",
    ]
    assert len(board) == space.leaderboard_top
    assert board["Rank"].tolist() == [1, 2]
    assert board["Average"].tolist() == sorted(board["Average"], reverse=True)
    for _, row in board.iterrows():
        runs = [run.value for run in reruns if run.user_attrs["rank"] == row["Conf."]]
        assert sorted([row["Run 1"], row["Run 2"]]) == pytest.approx(sorted(runs))
        assert row["Average"] == pytest.approx(np.mean(runs))
        assert row["Std"] == pytest.approx(np.std(runs, ddof=1))
        assert row["Solved"] == (row["Average"] >= 200)
        assert row["IQM"] == pytest.approx(np.mean(runs))  # two runs: nothing trimmed
        half = stats.t.ppf(0.975, 1) * np.std(runs, ddof=1) / np.sqrt(2)
        assert (row["CI low"], row["CI high"]) == pytest.approx(
            (np.mean(runs) - half, np.mean(runs) + half)
        )
        assert row["Solved rate"] == np.mean(np.array(runs) >= 200)
    assert board["vs 1st"][0] == "leader" and np.isnan(board["P(1st better)"][0])
    assert board["vs 1st"][1] in ("tied", "behind")
    # The top configurations are the best distinct parameter sets of the search.
    best = sorted(search.values(), key=lambda t: -t.value)
    assert board.loc[board["Conf."] == 1, "Search"].item() == pytest.approx(best[0].value)


def test_report_prints_the_leaderboard_table(smoke, capsys):
    assert main(["report", "smoke", "--results", str(smoke.parent)]) == 0
    out = capsys.readouterr().out
    assert "4/4 trials finished" in out and "Leaderboard: top 2" in out
    assert "Run 1" in out and "Average" in out and "Solved" in out
    board = pd.read_csv(smoke / "leaderboard.csv")
    table = out[out.index(" Rank ") :]
    header = table.splitlines()[0].split()
    assert header[header.index("Std") + 1 :][:4] == ["IQM", "95%", "CI", "Solved"]
    for _, row in board.iterrows():
        assert f"[{row['CI low']:.2f}, {row['CI high']:.2f}]" in table
        assert f"{row['IQM']:.2f}" in table
    mark = board["vs 1st"][1]  # the second row, against rank 1, in words and in the table
    verdict = {"tied": "Rank 1 is not separated at 95% from rank 2: with these seeds, which",
               "behind": "Rank 1 is separated from every other row at 95%."}[mark]  # fmt: skip
    assert verdict in out and f" {mark}\n" in table
    assert "CI: a 95% Student's t interval of the mean over the runs" in out
    # Seeded bootstrap, sorted everything: the same results give the same bytes.
    assert main(["report", "smoke", "--results", str(smoke.parent)]) == 0
    assert capsys.readouterr().out == out


def test_same_sweep_twice_gives_identical_scores(smoke, tmp_path):
    again = tmp_path / "results"
    assert main(["run", "smoke", "--results", str(again), "--workers", "2"]) == 0
    for phase in ("trials", "reruns"):
        for folder in sorted((smoke / phase).iterdir()):
            twin = again / "smoke" / phase / folder.name
            for name in ("scores.npy", "losses.npy", "eval.npy"):
                assert np.array_equal(
                    np.load(folder / name), np.load(twin / name), equal_nan=True
                ), f"{phase}/{folder.name}/{name}"
    assert (smoke / "leaderboard.csv").read_text() == (
        again / "smoke" / "leaderboard.csv"
    ).read_text()


def test_running_a_finished_sweep_again_reruns_nothing(smoke, capsys):
    before = {p: p.stat().st_mtime_ns for p in smoke.glob("*/*/result.json")}
    assert main(["run", "smoke", "--results", str(smoke.parent)]) == 0
    assert {p: p.stat().st_mtime_ns for p in smoke.glob("*/*/result.json")} == before
    assert len(trials_of(smoke, "smoke")) == 4
    # Each run is on the sweep's clock: the first did all 4 + 4 trials, this one none.
    first, *_, last = read_runs(smoke)
    assert (first.finished_before, first.finished_after, first.outcome) == (0, 8, "complete")
    assert (last.finished_before, last.finished_after, last.outcome) == (8, 8, "complete")
    assert first.seconds > last.seconds >= 0
    total = sum(r.seconds for r in read_runs(smoke))
    report = render_report(load_sweep(smoke))
    assert f"wall time {format_duration(total)} over {len(read_runs(smoke))} run(s)" in report


SLOW_SPACE = """\
agent: dqn
sampler: random
trials: 6
seed: 11
budget: {max_steps: 2500}
eval_episodes: 3
fixed: {buffer_size: 5000, learning_starts: 200, hidden_size: 32}
params:
  lr: [0.001, 0.0005, 0.0001]
  batch_size: [32, 64]
leaderboard: {top: 0}
"""


def kill_after_results(command: list[str], folder: Path, count: int) -> None:
    """Start ``command`` (a sweep), and once ``count`` of its trials have written their
    result, SIGKILL the driver and its workers, mid-trial."""
    process = subprocess.Popen(command, env=run_env(), start_new_session=True,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    deadline = time.monotonic() + 120
    while len(list(folder.glob("trials/*/result.json"))) < count:
        assert process.poll() is None, "the sweep ended before it could be interrupted"
        assert time.monotonic() < deadline
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def test_killed_sweep_resumes_without_repeating_or_losing_trials(write_space, results):
    path = write_space(SLOW_SPACE, name="resume")
    folder = results / "resume"
    # One trial at a time a worker: trials admitted together end on the same tick,
    # so a population of 3 could write all 6 results before the kill below.
    command = [SWEEPER, "run", str(path), "--results", str(results), "--workers", "2",
               "--side-by-side", "1"]  # fmt: skip
    kill_after_results(command, folder, 2)
    survivors = {p.parent.name: p.stat().st_mtime_ns for p in folder.glob("trials/*/result.json")}
    assert 2 <= len(survivors) < 6
    told = sum(1 for t in trials_of(folder, "resume") if t.state == TrialState.COMPLETE)

    done = subprocess.run(command, env=run_env(), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    trials = trials_of(folder, "resume")
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    orphans = [t for t in trials if t.state == TrialState.FAIL]
    assert len(complete) == 6  # the total stays as planned
    assert {t.user_attrs["label"] for t in complete} == {f"trial {n}" for n in range(6)}
    assert orphans and all(t.user_attrs["counted"] is False for t in orphans)
    # Orphans that had started training are retried with the same parameters,
    # seed and slot; one killed while being claimed (a few ms) never ran.
    retries = {t.user_attrs["retry_of"]: t for t in complete if "retry_of" in t.user_attrs}
    started = [t for t in orphans if t.user_attrs.get("claimed")]
    assert sorted(retries) == sorted(t.number for t in started)
    for orphan in started:
        retry = retries[orphan.number]
        assert retry.params == orphan.params
        for key in ("seed", "slot", "label"):
            assert retry.user_attrs[key] == orphan.user_attrs[key]
    assert "recovered" in done.stdout
    killed, resumed = read_runs(folder)
    assert killed.outcome is None and resumed.outcome == "complete"
    assert (resumed.finished_before, resumed.finished_after) == (told, 6)
    assert "1 ended unseen" in render_report(load_sweep(folder))
    # Trials finished before the kill were not run again.
    for name, mtime in survivors.items():
        assert (folder / "trials" / name / "result.json").stat().st_mtime_ns == mtime


def test_report_before_the_reruns_shows_search_scores(write_space, results, capsys):
    space = load_space(
        str(
            write_space(
                SLOW_SPACE.replace("{top: 0}", "{top: 2, seeds: 2}").replace(
                    "trials: 6", "trials: 2"
                ),
                name="early",
            )
        )
    )
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    heartbeat = Heartbeat()
    live = LiveStatus(folder, "test")
    work_phase(search, WorkerJob(search, reruns), heartbeat, live, quota=None)  # the search only
    heartbeat.stop()
    capsys.readouterr()
    report = render_report(load_sweep(folder))
    assert "No leaderboard yet" in report and "single-seed" in report.lower()
    assert "trial 0" in report and "trial 1" in report


def test_a_worker_claims_no_more_than_its_quota_until_it_is_used_up(
    write_space, results, monkeypatch
):
    """Workers started together get even quotas: once the first wave ends, a
    worker claims only what is left of its share, so the other finds its share
    still free instead of idling beside a whole population; after that it
    takes whatever is left."""
    import sweeper.run.worker as worker

    space = load_space(
        str(write_space(SLOW_SPACE.replace("trials: 6", "trials: 10"), name="share"))
    )
    folder, _ = prepare_sweep(space, results, None)
    search, reruns = Phase(SEARCH, space, folder), Phase(RERUNS, space, folder)
    create_studies([search, reruns])
    sizes = []

    def recorded(*args, **kwargs):
        claims = claim_batch(*args, **kwargs)
        sizes.append(len(claims))
        return claims

    claim_batch = worker.claim_batch
    monkeypatch.setattr(worker, "claim_batch", recorded)
    heartbeat = Heartbeat()
    live = LiveStatus(folder, "test")
    job = WorkerJob(search, reruns, side_by_side=4)
    assert work_phase(search, job, heartbeat, live, quota=6) == 10
    heartbeat.stop()
    # Equal budgets: the population of 4 ends on one tick; then 2 (the quota's
    # rest), then the 4 another worker would have taken.
    assert [size for size in sizes if size] == [4, 2, 4]


def test_a_different_space_under_the_same_name_is_refused(smoke, write_space, capsys):
    changed = load_space("smoke").source_file
    text = Path(changed).read_text().replace("trials: 4", "trials: 5")
    path = write_space(text, name="smoke")
    assert main(["run", str(path), "--results", str(smoke.parent)]) == 2
    assert "holds a sweep of a different space (trials changed)" in capsys.readouterr().err


def test_a_second_driver_on_the_same_sweep_is_refused(smoke, capsys):
    with driver_lock(smoke):
        assert main(["run", "smoke", "--results", str(smoke.parent)]) == 1
    assert "is being run by pid" in capsys.readouterr().err


def test_rdb_storage_is_recorded_and_reused(results, tmp_path, capsys):
    url = f"sqlite:///{tmp_path / 'sweeps.db'}"
    args = ["run", "smoke", "--results", str(results), "--workers", "1"]
    assert main([*args, "--storage", url]) == 0
    folder = results / "smoke"
    assert not (folder / "journal.log").exists()
    assert json.loads((folder / "sweep.json").read_text())["storage"] == url
    before = {p: p.stat().st_mtime_ns for p in folder.glob("*/*/result.json")}
    capsys.readouterr()
    assert main(args) == 0  # no --storage: reopened from the record, nothing re-run
    assert "4/4 trials finished" in capsys.readouterr().out
    assert not (folder / "journal.log").exists()
    assert {p: p.stat().st_mtime_ns for p in folder.glob("*/*/result.json")} == before
    assert main([*args, "--storage", f"sqlite:///{tmp_path / 'other.db'}"]) == 2
    assert "was created with storage" in capsys.readouterr().err


def test_storage_passwords_are_never_written(results, capsys, monkeypatch):
    url = "postgresql://sweeper:hunter2@db.example:5432/sweeps?password=hunter2"
    space = load_space("smoke")
    monkeypatch.setattr("sweeper.results.folder.create_tables", lambda *_: None)  # it "answered"
    folder, _ = prepare_sweep(space, results, url)
    record = (folder / "sweep.json").read_text()
    assert "hunter2" not in record
    assert "postgresql://sweeper:***@db.example:5432/sweeps?password=***" in record
    assert main(["report", "smoke", "--results", str(results)]) == 2
    assert "pass --storage with the full URL" in capsys.readouterr().err


TABULAR_SPACE = """
agent: qlearning_tabular
trials: 3
seed: 4
budget: {max_episodes: 3}
eval_episodes: 2
leaderboard: {top: 0}
"""


def test_one_rule_sizes_every_worker_population(write_space):
    """``sweeper run`` and ``sweeper worker`` size a worker's population by one rule:
    by sampler for agents that train populations, one for those that cannot."""
    dqn = load_space("random_dqn")
    tabular = load_space(str(write_space(TABULAR_SPACE)))
    assert worker_job(dqn, Path("x"), None).side_by_side == DEFAULT_SIDE_BY_SIDE["random"]
    assert worker_job(dqn, Path("x"), None, side_by_side=5).side_by_side == 5
    assert worker_job(tabular, Path("x"), None).side_by_side == 1
    assert worker_job(tabular, Path("x"), None, side_by_side=8).side_by_side == 1


def test_a_worker_on_a_tabular_sweep_claims_one_trial_at_a_time(write_space, tmp_path):
    """A remote worker (``sweeper worker``) on a sweep of an agent that trains one
    run at a time claims one trial, finishes it, then claims the next: it never
    holds trials it is not training."""
    space = load_space(str(write_space(TABULAR_SPACE)))
    results = tmp_path / "results"
    url = f"sqlite:///{tmp_path / 'sweep.db'}"
    folder, url = prepare_sweep(space, results, url)
    job = worker_job(space, folder, url)
    create_studies([job.search, job.reruns])
    assert main(["worker", space.name, "--storage", url, "--results", str(results)]) == 0
    trials = optuna.load_study(study_name=space.name, storage=url).get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 3
    ordered = sorted(trials, key=lambda t: t.datetime_start)
    for done, claimed_next in itertools.pairwise(ordered):
        assert claimed_next.datetime_start >= done.datetime_complete


def test_a_search_of_one_trial_still_starts_a_worker_for_the_re_runs(write_space, tmp_path):
    """The driver starts as many workers as the search and the re-runs ahead have work
    for: one search trial with 4 re-runs to come wants two (the second shares the
    re-runs once the search is done); once the re-runs are queued, those left."""
    space = load_space(str(write_space(TABULAR_SPACE.replace("top: 0", "top: 1, seeds: 4"))))
    folder, url = prepare_sweep(space, tmp_path / "results", None)
    job = worker_job(space, folder, url)
    create_studies([job.search, job.reruns])
    assert reruns_ahead(space, job.reruns) == 4
    study = job.reruns.open_study()
    study.enqueue_trial({}, user_attrs={"rank": 1, "run": 1})
    assert reruns_ahead(space, job.reruns) == 1
    no_board = load_space(str(write_space(TABULAR_SPACE, name="alone")))
    assert reruns_ahead(no_board, Phase(RERUNS, no_board, folder)) == 0
