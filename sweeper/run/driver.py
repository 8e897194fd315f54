"""The sweep driver: search phase, then leaderboard phase, each run by worker processes.

    space --> search study --(workers)--> trials/<n>/ --> top N configs
          --> re-run study --(workers)--> reruns/<n>/ --> leaderboard.csv

Running the same command again resumes: finished trials stay finished, queued
and unfinished ones are run, and the total stays as planned.
"""

from __future__ import annotations

import dataclasses
import json
import multiprocessing
import multiprocessing.connection
import os
import shutil
import signal
import socket
import sys
from collections.abc import Callable
from pathlib import Path

import optuna
import pandas as pd
from optuna.trial import TrialState

from agents import get_agent
from sweeper.results import artifacts, journal
from sweeper.results.history import RunLog
from sweeper.results.journal import JOURNAL_FILE
from sweeper.results.leaderboard import leaderboard
from sweeper.results.locks import CLAIM_LOCK, DRIVER_LOCK, driver_lock
from sweeper.results.study import (
    RERUNS,
    SEARCH,
    make_pruner,
    open_storage,
    redact,
    resolve_storage,
    storage_record,
)
from sweeper.run.claims import (
    alive,
    counts_towards_plan,
    even_quota,
    finished_in_plan,
    recover_dead,
    recover_worker,
)
from sweeper.run.phases import Phase
from sweeper.run.progress import LIVE_DIR, WORKER_LOG, ProgressDisplay, live_path, standing
from sweeper.run.worker import EXIT_DISK, EXIT_INTERRUPTED, WorkerJob, unfinished, work_sweep
from sweeper.space import SearchSpace

SWEEP_RECORD = "sweep.json"
# Trials one worker trains side by side (agents that support populations).
# 32 is where throughput stops growing (docs/PERFORMANCE.md: the K=128 mix is
# no faster); TPE learns from finished trials, so it gets smaller populations.
DEFAULT_POPULATION = {"random": 32, "grid": 32, "tpe": 16}
LEADERBOARD_CSV = "leaderboard.csv"
# What a run writes in the sweep's folder (besides files it replaces atomically,
# which replace a symlink rather than write through it).
RUN_WRITES = (*artifacts.TRIALS_DIR.values(), artifacts.PLOTS_DIR, LIVE_DIR, WORKER_LOG,
              JOURNAL_FILE, journal.DAMAGED_FILE, journal.RESERVE_FILE, journal.LOCK_FILE,
              CLAIM_LOCK, DRIVER_LOCK)  # fmt: skip


class SweepMismatch(ValueError):
    """The results folder holds a sweep made from a different space."""


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


def sweep_dir(results_root: Path, name: str) -> Path:
    """``results_root/name``, refusing names that would land outside it."""
    root = results_root.resolve()
    target = (root / name).resolve()
    if target.parent != root:
        raise ValueError(f"sweep name {name!r} would write outside {results_root}")
    return target


class ResultsUnwritable(ValueError):
    """The results folder cannot take the sweep's files."""


MIN_FREE_BYTES = 200 * 2**20


def check_writable(folder: Path) -> None:
    """Fail before any training if ``folder`` cannot be written or is nearly full."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".write-test"
        artifacts.write_file_atomic(probe, b"ok")
        probe.unlink()
    except OSError as error:
        raise ResultsUnwritable(
            f"{folder}: cannot write results there ({error.strerror or error})"
        ) from None
    free = shutil.disk_usage(folder).free
    if free < MIN_FREE_BYTES:
        raise ResultsUnwritable(
            f"{folder}: only {free / 2**20:.0f} MiB free, {MIN_FREE_BYTES / 2**20:.0f} MiB needed"
        )


def prepare_sweep(
    space: SearchSpace, results_root: Path, storage_url: str | None
) -> tuple[Path, str | None]:
    """Create the sweep's folder and record, or check that an existing one matches
    (same space, same storage). Returns the folder and the storage URL to use.

    Nothing is written before every check has passed and a storage URL has
    answered: a sweep refused, or one whose database is down, leaves no folder
    behind that a later run would have to be told about."""
    folder = sweep_dir(results_root, space.name)
    for part in RUN_WRITES:  # a symlink in the sweep's folder must not take a write elsewhere
        artifacts.sweep_path(folder, part)
    resolved = json.loads(json.dumps(space.to_dict()))
    record_path = folder / SWEEP_RECORD
    record = artifacts.read_json(record_path) if record_path.exists() else None
    if record is not None:
        storage_url = resolve_storage(record["storage"], storage_url, folder)
        recorded = record["space"]
        if recorded != resolved:
            changed = sorted(
                k for k in set(recorded) | set(resolved) if recorded.get(k) != resolved.get(k)
            )
            raise SweepMismatch(
                f"{folder} holds a sweep of a different space ({', '.join(changed)} changed); "
                "use --name to start a new sweep"
            )
    if storage_url is not None:
        open_storage(storage_url, folder)  # connects: a storage that does not answer stops here
    check_writable(folder)
    if record is None:
        artifacts.write_json_atomic(
            record_path,
            {
                "space": resolved,
                "source_file": space.source_file,
                "storage": storage_record(storage_url),
            },
        )
    return folder, storage_url


def warn(message: str) -> None:
    print(f"sweeper: warning: {message}", file=sys.stderr)


def repair_storage(folder: Path, storage_url: str | None, log: Callable[[str], None]) -> None:
    """Set aside what damaged the sweep's journal before anything appends to it
    (``sweeper.results.journal``). Under the driver lock."""
    if storage_url is not None:
        return
    found = journal.repair(folder / JOURNAL_FILE)
    if found is not None:
        aside = found.path.with_name(journal.DAMAGED_FILE)
        log(f"{found.path}: {found.where()} (damaged); set aside in {aside}, "
            f"{len(found.records)} records kept")  # fmt: skip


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


def remaining_work(phase: Phase) -> int:
    trials = phase.open_study().get_trials(deepcopy=False)
    queued = sum(1 for t in trials if t.state == TrialState.WAITING)
    taken = sum(1 for t in trials if counts_towards_plan(t))
    return queued + max(0, phase.planned_new - taken)


class SweepStopped(RuntimeError):
    """The sweep stopped before its end: interrupted, or its results cannot be written."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code


# Workers that fail one after another before training anything (each held no
# trial when it died, and no trial finished in between) point at the machine
# or the sweep, never at one trial: after this many the driver stops with one
# line instead of starting replacements forever. Only a worker's own failures
# count (an exception, a crash signal); one killed from outside (KILLED: a
# user, a stress test, the end of a job) says nothing about the next.
MAX_BARREN_DEATHS = 5
KILLED = (-signal.SIGKILL, -signal.SIGTERM, -signal.SIGINT, -signal.SIGHUP)


class Supervisor:
    """Runs worker processes, replaces any that die, and turns Ctrl-C into a clean stop.

    A worker that dies (SIGKILL, a crash) has its running trials settled at
    once (failed, queued for a retry) and a new worker takes its place, unless
    workers keep dying before they train anything (``MAX_BARREN_DEATHS``). The
    first Ctrl-C asks every worker to stop at its next episode end (their
    trials are queued again as they were); a second one kills them at once.
    ``finished()`` counts the sweep's finished trials.
    """

    def __init__(self, job: WorkerJob, workers: int, log: Callable[[str], None],
                 tick: Callable[[], None] = lambda: None,
                 finished: Callable[[], int] = lambda: 0) -> None:  # fmt: skip
        self.job, self.workers, self.log, self.tick = job, workers, log, tick
        self.finished = finished
        self.context = multiprocessing.get_context("spawn")
        self.processes: dict[int, multiprocessing.process.BaseProcess] = {}
        self.interrupts = 0
        self.disk_error = False
        self.gave_up: str | None = None
        self.replaced = 0
        self.barren = 0  # deaths in a row of workers that held no trial
        self.finished_at_death = 0

    def start(self, job: WorkerJob) -> None:
        job = dataclasses.replace(job, driver=os.getpid())
        process = self.context.Process(target=worker_main, args=(job,), name="sweeper-worker")
        process.start()
        self.processes[process.sentinel] = process

    def on_interrupt(self, *_: object) -> None:
        self.interrupts += 1
        if self.interrupts == 1:
            self.log("\ninterrupted: stopping workers at their next episode end "
                     "(press Ctrl-C again to stop at once)")  # fmt: skip
            self.signal_all(signal.SIGTERM)
        else:
            self.signal_all(signal.SIGKILL)

    def signal_all(self, sig: int) -> None:
        for process in self.processes.values():
            if process.pid and process.is_alive():
                os.kill(process.pid, sig)

    def run(self, quota: int, rerun_quota: int) -> int:
        """Run until every worker has finished; returns how many had to be replaced."""
        previous = signal.signal(signal.SIGINT, self.on_interrupt)
        try:
            self.finished_at_death = self.finished()
            for _ in range(self.workers):
                self.start(dataclasses.replace(self.job, quota=quota, rerun_quota=rerun_quota))
            while self.processes:
                ready = multiprocessing.connection.wait(list(self.processes), timeout=1.0)
                for sentinel in ready:
                    self.reap(self.processes.pop(sentinel))
                self.tick()
        finally:
            signal.signal(signal.SIGINT, previous)
        if self.interrupts:
            raise SweepStopped("interrupted", 130)
        if self.gave_up:
            raise SweepStopped(self.gave_up, 1)
        if self.disk_error:
            raise SweepStopped("results could not be written (disk full or not writable)", 1)
        return self.replaced

    def reap(self, process: multiprocessing.process.BaseProcess) -> None:
        process.join()
        code = process.exitcode
        if code in (0, EXIT_INTERRUPTED):
            return
        worker = f"{socket.gethostname()}:{process.pid}"
        live_path(self.job.search.sweep_dir, worker).unlink(missing_ok=True)  # not shown any more
        artifacts.remove_leftovers(self.job.search.sweep_dir, process.pid)  # killed mid-write
        if code == EXIT_DISK:
            # It queued its trials again before it exited, unless the storage was
            # full too; then the room the journal kept for this is freed, and
            # whatever it left RUNNING is queued here, still without an attempt.
            self.stop_all(disk_error=True)
            journal.release_reserve(self.job.search.sweep_dir)
            self.settle(worker, "stopped: results could not be written", kind="interrupted")
            return
        why = f"worker {worker} died (exit code {code})"
        settled = self.settle(worker, why, kind="died")
        if settled is None:
            return
        self.log(f"{why}; its {settled} running trial(s) are queued for a retry")
        if code not in KILLED:
            self.count_barren(settled, code)
        if not self.interrupts and not self.disk_error and not self.gave_up:
            self.replaced += 1
            self.start(dataclasses.replace(self.job, quota=None, rerun_quota=None))

    def settle(self, worker: str, why: str, kind: str) -> int | None:
        """Settle a finished worker's RUNNING trials; None if the storage cannot be
        written now (then they stay RUNNING and the next run recovers them)."""
        try:
            return sum(recover_worker(p.open_study(), p, worker, why, kind=kind)
                       for p in (self.job.search, self.job.reruns))  # fmt: skip
        except OSError as error:
            self.log(f"{why}; its trials stay RUNNING until the next run ({error})")
            self.stop_all(disk_error=True)
            return None

    def count_barren(self, settled: int, code: int | None) -> None:
        """Give up once workers keep dying before they train anything."""
        try:
            finished = self.finished()
        except Exception:  # the storage's own error shows elsewhere; count as no progress
            finished = self.finished_at_death
        if settled or finished != self.finished_at_death:
            self.barren = 0
        self.finished_at_death = finished
        self.barren += not settled
        if self.barren >= MAX_BARREN_DEATHS:
            where = self.job.log_file or "the output above"
            self.gave_up = (
                f"workers keep dying before they train anything ({self.barren} in a row, "
                f"the last with exit code {code}; see {where} for why)"
            )
            self.log(self.gave_up)
            self.stop_all()

    def stop_all(self, disk_error: bool = False) -> None:
        self.disk_error = self.disk_error or disk_error
        self.signal_all(signal.SIGTERM)


def worker_main(job: WorkerJob) -> None:
    if job.log_file is not None:  # the driver's live panel owns the terminal
        fd = os.open(job.log_file, os.O_WRONLY | os.O_APPEND | os.O_CREAT, artifacts.FILE_MODE)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
    sys.exit(work_sweep(job))


def run_sweep(
    space: SearchSpace,
    results_root: Path,
    *,
    storage_url: str | None = None,
    workers: int | None = None,
    population: int | None = None,
    interactive: bool | None = None,
) -> pd.DataFrame | None:
    """Run (or resume) a whole sweep; returns the leaderboard, if the space has one.

    ``interactive`` draws a live progress panel (default: when stdout is a
    terminal); otherwise progress comes as plain log lines."""
    folder, storage_url = prepare_sweep(space, results_root, storage_url)
    workers = workers or default_workers()
    population = population or DEFAULT_POPULATION[space.sampler]
    if not all(get_agent(agent).train_population for agent in space.agents):
        population = 1  # agents that train one run at a time: claim one at a time
    search = Phase(SEARCH, space, folder, storage_url)
    reruns = Phase(RERUNS, space, folder, storage_url)
    with driver_lock(folder):
        repair_storage(folder, storage_url, warn)
        if storage_url is None:
            journal.keep_reserve(folder)
        create_studies([search, reruns])
        phases = [(SEARCH, space.trials, search.open_study()), (RERUNS, 0, reruns.open_study())]
        display = ProgressDisplay(folder, phases, interactive)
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
            f"{space.seed}), {workers} worker(s) training up to {population} at once, "
            f"storage {redact(storage_url)}, in {folder}"
        )
        log_file = display.worker_log
        job = WorkerJob(search, reruns, population=population,
                        log_file=None if log_file is None else str(log_file))  # fmt: skip
        run_log = RunLog(folder, lambda: finished_trials(search, reruns), workers)
        outcome = "error"
        try:
            board = _run_phases(space, search, reruns, job, workers, remaining, display, run_log)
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


def _run_phases(space: SearchSpace, search: Phase, reruns: Phase, job: WorkerJob, workers: int,
                remaining: int, display: ProgressDisplay,
                run_log: RunLog) -> pd.DataFrame | None:  # fmt: skip
    """The workers' part of ``run_sweep``, then the leaderboard."""
    log = display.log
    if (
        remaining
        or remaining_work(reruns)
        # trials still running elsewhere may fail and come back: wait and help
        or any(unfinished(p.open_study(), p) for p in (search, reruns))
        or (space.leaderboard_top and not reruns.open_study().get_trials())
    ):
        count = max(1, min(workers, remaining or workers))

        def tick() -> None:
            display.tick()
            run_log.beat()

        try:
            with display:
                Supervisor(job, count, log, tick, lambda: finished_trials(search, reruns)).run(
                    quota=even_quota(remaining, count),
                    rerun_quota=even_quota(space.reruns, count),
                )
        except SweepStopped as stopped:
            log(stopped_message(search, reruns, str(stopped)))
            raise
    if space.leaderboard_top == 0:
        return None
    board = leaderboard(search.open_study().get_trials(), reruns.open_study().get_trials(),
                        space)  # fmt: skip
    write_leaderboard(search.sweep_dir, board)
    return board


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
