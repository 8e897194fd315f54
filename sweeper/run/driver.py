"""The sweep driver: search phase, then leaderboard phase, each run by worker processes.

    space --> search study --(workers)--> trials/<n>/ --> top N configs
          --> re-run study --(workers)--> reruns/<n>/ --> leaderboard.csv

Running the same command again resumes: finished trials stay finished, queued
and unfinished ones are run, and the total stays as planned.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
from pathlib import Path

import optuna
import pandas as pd
from optuna.trial import TrialState

from sweeper.results import artifacts, journal, racing
from sweeper.results.folder import prepare_sweep, repair_storage, warn
from sweeper.results.history import RunLog, format_duration, time_limit_outcome
from sweeper.results.layout import LEADERBOARD_CSV, sweep_dir
from sweeper.results.leaderboard import leaderboard
from sweeper.results.locks import driver_lock
from sweeper.results.standing import finished_in_plan, standing
from sweeper.results.study import RERUNS, SEARCH, make_pruner, open_storage, redact
from sweeper.run.claims import alive, even_quota, recover_dead
from sweeper.run.phases import Phase
from sweeper.run.progress import ProgressDisplay
from sweeper.run.supervisor import Supervisor, SweepStopped
from sweeper.run.worker import (
    STOPPED_AT_TIME_LIMIT,
    WorkerJob,
    remaining_work,
    unfinished,
    worker_job,
)
from sweeper.space import Space
from sweeper.space.schema import DEFAULT_WORKERS


def create_studies(phases: list[Phase]) -> None:
    """Create both studies (once); the search study also records the resolved
    space, so a worker or a report can find everything in the storage alone."""
    for phase in phases:
        study = optuna.create_study(
            study_name=phase.study_name,
            storage=open_storage(phase.storage_url, phase.sweep_dir),
            direction="maximize",
            pruner=make_pruner(phase.space.pruner),
            load_if_exists=True,
        )
        if phase.kind == SEARCH and "space" not in study.user_attrs:
            study.set_user_attr("space", json.loads(json.dumps(phase.space.to_dict())))


def create_sweep(space: Space, results_root: Path, storage_url: str | None = None) -> Path:
    """Create a sweep and run nothing: its folder and record, its storage's tables,
    its two studies (the search study recording the space). Workers started
    together afterwards (``sweeper worker``, a Slurm array) then only join it,
    and never race to create any of it. Again on an existing sweep, it checks
    that the space is the same and changes nothing. Returns the sweep's folder.

    If it fails (a storage that takes no write, Ctrl-C), it takes back every file
    and folder it made, so nothing is left that a later command would take for
    a sweep (its record, its lock)."""
    folder = sweep_dir(results_root, space.name)
    missing = [p for p in (folder, *folder.parents) if not p.exists()]
    before = set() if missing else set(os.listdir(folder))
    folder, storage_url = prepare_sweep(space, results_root, storage_url)
    try:
        with driver_lock(folder):
            _make_ready(worker_job(space, folder, storage_url))
    except BaseException:
        _take_back(folder, before, missing)
        raise
    return folder


def _take_back(folder: Path, before: set[str], missing: list[Path]) -> None:
    """Remove what a failed ``create_sweep`` made: the entries of ``folder`` that
    were not in ``before``, then the ``missing`` folders it made, deepest first
    (each only if empty)."""
    made = set(os.listdir(folder)) - before if folder.is_dir() else set()
    for path in (folder / name for name in sorted(made)):
        with contextlib.suppress(OSError):
            if path.is_dir() and not path.is_symlink():
                path.rmdir()
            else:
                path.unlink()
    for path in missing:
        with contextlib.suppress(OSError):
            path.rmdir()


def _make_ready(job: WorkerJob) -> None:
    """What ``create_sweep`` and ``run_sweep`` do under the driver lock before any
    worker starts: the journal repaired and its reserve kept, the studies created."""
    folder, storage_url = job.search.sweep_dir, job.search.storage_url
    repair_storage(folder, storage_url, warn)
    if storage_url is None:
        journal.keep_reserve(folder)
    create_studies([job.search, job.reruns])


def expected_steps(space: Space) -> float | None:
    """The env steps a search trial spends on average under the space's pruner, for
    the ETA (None: every trial is counted at its whole budget)."""
    budget = getattr(space, "budget", None)  # a search's; a comparison has no pruner
    if not space.pruner.active or budget is None or budget.max_steps is None:
        return None
    return space.pruner.expected_steps(budget.max_steps)


def run_sweep(
    space: Space,
    results_root: Path,
    *,
    storage_url: str | None = None,
    workers: int | None = None,
    side_by_side: int | None = None,
    interactive: bool | None = None,
    time_limit: float | None = None,
) -> pd.DataFrame | None:
    """Run (or resume) a whole sweep; returns the leaderboard, if the space has one.

    ``interactive`` draws a live progress panel (default: when stdout is a
    terminal); otherwise progress comes as plain log lines. ``time_limit``
    (seconds; default: the space's ``time_limit``) is how long from now workers
    claim new trials: those running then train to their end, and if work is
    left the run stops with ``SweepStopped`` (``STOPPED_AT_TIME_LIMIT``)."""
    started = time.time()
    folder, storage_url = prepare_sweep(space, results_root, storage_url)
    workers = workers or DEFAULT_WORKERS
    time_limit = time_limit or space.time_limit
    job = worker_job(space, folder, storage_url, side_by_side)
    if time_limit is not None:
        job = dataclasses.replace(job, deadline=started + time_limit)
    search, reruns = job.search, job.reruns
    with driver_lock(folder):
        _make_ready(job)
        phases = [(SEARCH, space.trials, search.open_study()), (RERUNS, 0, reruns.open_study())]
        display = ProgressDisplay(folder, phases, interactive, expected_steps(space))
        log = display.log
        recovered = sum(recover_dead(p.open_study(), p) for p in (search, reruns))
        for pid in artifacts.leftover_writers(folder):  # of a run killed mid-write
            if not alive(pid):
                artifacts.remove_leftovers(folder, pid)
        if recovered:
            log(f"recovered {recovered} trial(s) left running by an earlier run; "
                "each is queued again with the same parameters and seed")  # fmt: skip
        remaining = remaining_work(search)
        log(
            f"sweep {space.name}: {space.trials} trials ({space.sampler} sampler, seed "
            f"{space.seed}), {workers} worker(s) training {at_once(job)}, "
            f"storage {redact(storage_url)}, in {folder}"
            + ("" if time_limit is None else
               f"; no new trial after {format_duration(time_limit)} (time limit)")
        )  # fmt: skip
        log_file = display.worker_log
        job = dataclasses.replace(job, log_file=None if log_file is None else str(log_file))
        run_log = RunLog(folder, lambda: finished_trials(search, reruns), workers)
        outcome = "error"
        try:
            board = _run_phases(space, search, reruns, job, workers, remaining, display, run_log,
                                time_limit)  # fmt: skip
            outcome = "complete"
            return board
        except SweepStopped as stopped:
            outcome = str(stopped)  # "interrupted", or why it could not go on
            raise
        except KeyboardInterrupt:
            outcome = "interrupted"
            raise
        finally:
            run_log.end(outcome)


def _run_phases(space: Space, search: Phase, reruns: Phase, job: WorkerJob, workers: int,
                remaining: int, display: ProgressDisplay, run_log: RunLog,
                time_limit: float | None) -> pd.DataFrame | None:  # fmt: skip
    """The workers' part of ``run_sweep``, then the leaderboard."""
    log = display.log
    if work_left(space, search, reruns, remaining):
        count = max(1, min(workers, remaining + reruns_ahead(space, reruns) or workers))
        announced = False

        def tick() -> None:
            nonlocal announced
            display.tick()
            run_log.beat()
            if job.past_deadline and not announced:
                announced = True
                log("time limit reached: no new trial is claimed; those running train to "
                    "their end (Ctrl-C stops them now, queued again)")  # fmt: skip

        try:
            with display:
                Supervisor(job, count, log, tick, lambda: finished_trials(search, reruns)).run(
                    quota=even_quota(remaining, count),
                    rerun_workers=count,
                )
            if job.past_deadline and work_left(space, search, reruns, remaining_work(search)):
                raise SweepStopped(time_limit_outcome(time_limit), STOPPED_AT_TIME_LIMIT)
        except SweepStopped as stopped:
            log(stopped_message(search, reruns, str(stopped)))
            raise
    if space.leaderboard_top == 0:
        return None
    board = leaderboard(search.open_study().get_trials(), reruns.open_study().get_trials(),
                        space)  # fmt: skip
    write_leaderboard(search.sweep_dir, board)
    return board


def reruns_ahead(space: Space, reruns: Phase) -> int:
    """The re-runs still to train: those queued, or, before any is, the first round's
    (``Space.reruns``). A search of one trial with 5 re-runs wants two workers: the
    second waits for the search, then shares the re-runs."""
    if not space.leaderboard_top:
        return 0
    if reruns.open_study().get_trials(deepcopy=False):
        return remaining_work(reruns)
    return space.reruns


def work_left(space: Space, search: Phase, reruns: Phase, remaining: int) -> bool:
    """Whether the sweep has work for its workers: ``remaining`` search trials to
    claim, re-runs queued, trials still running elsewhere (they may fail and come
    back: wait and help), or a leaderboard round to queue."""
    return bool(
        remaining
        or remaining_work(reruns)
        or any(unfinished(p.open_study(), p) for p in (search, reruns))
        or (space.leaderboard_top and leaderboard_due(search, reruns))
    )


def at_once(job: WorkerJob) -> str:
    """How many trials each worker trains side by side, in words."""
    if job.search.population_based:
        return f"one population at a time (its leaderboard: up to {job.side_by_side} at once)"
    return f"up to {job.side_by_side} at once"


def leaderboard_due(search: Phase, reruns: Phase) -> bool:
    """Whether the leaderboard has a round to queue: its first, once the search is
    done, or the next of a race or its confirmation (``racing.standing``)."""
    trials = reruns.open_study().get_trials(deepcopy=False)
    return not trials or bool(racing.standing(trials, search.space).due)


def finished_trials(*phases: Phase) -> int:
    """Trials of these phases that finished and count towards the plan."""
    return sum(
        1 for phase in phases for t in phase.open_study().get_trials(deepcopy=False)
        if finished_in_plan(t)
    )  # fmt: skip


def stopped_message(search: Phase, reruns: Phase, why: str) -> str:
    """How far a stopped sweep got: finished and queued trials of the search and,
    once they are queued, of the re-runs."""
    counts, queued = [], 0
    for phase, what in ((search, "search trials"), (reruns, "re-runs")):
        trials = phase.open_study().get_trials(deepcopy=False)
        if phase is reruns and not trials:
            continue
        now = standing(phase.kind, phase.planned_new, trials, [])
        counts.append(f"{now.finished}/{now.planned} {what}")
        queued += sum(1 for t in trials if t.state == TrialState.WAITING)
    return (
        f"{why}: {' and '.join(counts)} finished, {queued} queued to run again. "
        "Run the same command again to resume."
    )


def write_leaderboard(folder: Path, board: pd.DataFrame) -> Path:
    path = folder / LEADERBOARD_CSV
    artifacts.write_file_atomic(path, board.to_csv(index=False).encode())
    return path
