"""Worker processes, supervised: started, replaced when they die, stopped cleanly.

The driver (``sweeper.run.driver``) decides what the workers do; this module
owns the processes themselves. Workers are plain processes, not a pool: the
supervisor needs to know *which* worker died, settle only its trials and start
a replacement while the others keep going (a process pool such as joblib's
loky breaks as a whole when one worker is killed).
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import multiprocessing.connection
import os
import signal
import socket
import sys
from collections.abc import Callable, Iterator

from sweeper.results import artifacts, journal
from sweeper.results.folder import ResultsUnwritable, check_writable
from sweeper.results.layout import live_path
from sweeper.run.claims import recover_worker
from sweeper.run.worker import EXIT_DISK, EXIT_INTERRUPTED, EXIT_TIME_LIMIT, WorkerJob, work_sweep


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

    A worker that dies (SIGKILL, a crash, or an exit while it still holds trials)
    has its running trials settled at once (failed, queued for a retry) and a new
    worker takes its place, unless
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
        with _main_untouched():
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

    def run(self, quota: int, rerun_workers: int) -> int:
        """Run until every worker has finished; returns how many had to be replaced."""
        previous = signal.signal(signal.SIGINT, self.on_interrupt)
        try:
            self.finished_at_death = self.finished()
            for _ in range(self.workers):
                self.start(dataclasses.replace(self.job, quota=quota, rerun_workers=rerun_workers))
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
        worker = f"{socket.gethostname()}:{process.pid}"
        if code in (0, EXIT_INTERRUPTED, EXIT_TIME_LIMIT):
            self.reap_ended(worker, code)
            return
        live_path(self.job.search.sweep_dir, worker).unlink(missing_ok=True)  # not shown any more
        artifacts.remove_leftovers(self.job.search.sweep_dir, process.pid)  # killed mid-write
        if code == EXIT_DISK and self.disk_is_full():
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
            self.start(dataclasses.replace(self.job, quota=None, rerun_workers=None))

    def disk_is_full(self) -> bool:
        """Whether the results folder really cannot take files now: a worker's exit
        code says so (``EXIT_DISK``), but a plugin's ``os._exit(4)`` says the same."""
        try:
            check_writable(self.job.search.sweep_dir)
        except ResultsUnwritable:
            return True
        return False

    def reap_ended(self, worker: str, code: int) -> None:
        """A worker that exited as a finished or stopped one does holds no trial; one
        that still holds some left without settling them (a plugin's ``os._exit``):
        a death, whatever its exit code. Its trials are retried and it is replaced."""
        asked = bool(self.interrupts or self.disk_error or self.gave_up)
        why = f"worker {worker} exited (exit code {code}) while it held trials"
        settled = self.settle(worker, why, kind="interrupted" if asked else "died")
        if not settled or asked:
            return
        self.log(f"{why}; its {settled} running trial(s) are queued for a retry")
        self.count_barren(settled, code)
        self.replaced += 1
        self.start(dataclasses.replace(self.job, quota=None, rerun_workers=None))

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


@contextlib.contextmanager
def _main_untouched() -> Iterator[None]:
    """While a worker process starts. Each is a fresh process (multiprocessing's
    ``spawn``), which would first run the caller's ``__main__`` again, found by its
    ``__file__`` (or ``__spec__``, for ``python -m``): a script without
    ``if __name__ == "__main__":`` would then start the whole sweep again in every
    worker, each refused with ``DriverBusy``. A worker needs nothing of the
    script (its job is data; agents and envs come from their modules, imported
    by name in every process, docs/EXTENDING.md), so meanwhile ``__main__``
    names no file, as in a notebook, and multiprocessing leaves it alone."""
    main = sys.modules.get("__main__")
    saved = {key: vars(main)[key] for key in ("__file__", "__spec__")
             if main is not None and key in vars(main)}  # fmt: skip
    if "__file__" in saved:
        del main.__file__
    if "__spec__" in saved:
        main.__spec__ = None
    try:
        yield
    finally:
        for key, value in saved.items():
            setattr(main, key, value)


def worker_main(job: WorkerJob) -> None:
    if job.log_file is not None:  # the driver's live panel owns the terminal
        fd = os.open(job.log_file, os.O_WRONLY | os.O_APPEND | os.O_CREAT, artifacts.FILE_MODE)
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
    sys.exit(work_sweep(job))
