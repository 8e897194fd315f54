"""How long a sweep has run: one record per ``sweeper run`` of it, in ``runs.json``.

A sweep that was stopped and resumed took the sum of its runs' times, which
no single log shows; ``sweeper report`` prints that sum. Each record holds
when the run started, how long it ran, how it ended and how many trials
were finished before and after it. The record is rewritten (atomically)
while the run lasts (every second at first, every ``BEAT_S`` seconds
after five minutes: ``beat_interval``), so a run that was killed
outright (SIGKILL, a power cut) still counts up to its last beat; its
``outcome`` stays ``None``.

A ``runs.json`` that cannot be read (not JSON, not run records) stops
``sweeper report`` with one line naming it (``artifacts.DamagedFile``), like
any damaged file of a sweep. ``sweeper run`` is its writer, and a sweep must
not stop over its clock: it sets the file aside as ``runs.json.damaged``
(kept, for whoever wants the old times back), says so in one warning line,
and starts a new record, so the wall time then counts from that run.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from agents.validation import show
from sweeper.results import artifacts
from sweeper.results.artifacts import DamagedFile
from sweeper.results.layout import RUNS_JSON

BEAT_S = 30.0
FIRST_BEAT_S = 1.0


def beat_interval(elapsed: float) -> float:
    """Seconds between beats after ``elapsed`` seconds of a run: a tenth of the
    time so far, from one second up to ``BEAT_S``. A run killed outright is
    counted to its last beat, so a short run loses at most a second or a tenth
    of its time (a fixed 30 s beat counted a 25 s run as 0 s)."""
    return min(BEAT_S, max(FIRST_BEAT_S, elapsed / 10))


@dataclass
class RunRecord:
    started: str  # ISO 8601, UTC
    seconds: float  # wall time so far (to the last beat, if the run was killed)
    outcome: str | None  # "complete", "interrupted", why it stopped, "error"; None: no end seen
    finished_before: int  # search trials and re-runs finished when it started
    finished_after: int
    workers: int


def read_runs(folder: Path) -> list[RunRecord]:
    """The sweep's runs, oldest first; [] for a sweep run before this was kept."""
    path = folder / RUNS_JSON
    if not path.exists():
        return []
    return [_run_record(entry, path, i) for i, entry in enumerate(artifacts.read_json(path))]


def _run_record(entry: Any, path: Path, index: int) -> RunRecord:
    """One entry of ``runs.json``, checked: the report sums the seconds."""
    try:
        record = RunRecord(**entry)
    except TypeError as error:  # not an object, or not a RunRecord's fields
        raise DamagedFile(path, f"entry {index}: not a run record ({error})") from None
    if type(record.seconds) not in (int, float) or not 0 <= record.seconds < math.inf:
        raise DamagedFile(path, f"entry {index}: seconds: expected a number of seconds, "
                                f"got {show(record.seconds)}")  # fmt: skip
    return record


def earlier_runs(folder: Path) -> list[RunRecord]:
    """The runs before this one, for the writer: a damaged ``runs.json`` is set
    aside (see the module's docstring) rather than stopping the sweep."""
    try:
        return read_runs(folder)
    except DamagedFile as damaged:
        try:
            kept = f"set aside as {artifacts.set_aside(damaged.path, 'damaged').name}"
        except OSError as error:  # a folder that refuses writes: the run says so itself
            kept = f"cannot set it aside ({error.strerror or error})"
        print(f"sweeper: warning: {damaged}; {kept}, the wall time now counts from this run",
              file=sys.stderr)  # fmt: skip
        return []


class RunLog:
    """The record of the current run, kept up to date in ``runs.json``.

    ``finished()`` counts the sweep's finished trials (search and re-runs)."""

    def __init__(self, folder: Path, finished: Callable[[], int], workers: int) -> None:
        self.path, self.finished = folder / RUNS_JSON, finished
        self.warned = False
        self.earlier = earlier_runs(folder)
        self.start = time.monotonic()
        self.last_beat = self.start
        now = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
        count = finished()
        self.record = RunRecord(now, 0.0, None, count, count, workers)
        self._write()

    def beat(self) -> None:
        """Called often (every second or so); writes when a beat is due."""
        now = time.monotonic()
        if now - self.last_beat >= beat_interval(now - self.start):
            self._update()

    def end(self, outcome: str) -> None:
        self.record.outcome = outcome
        self._update()

    def _update(self) -> None:
        self.last_beat = time.monotonic()
        self.record.seconds = round(self.last_beat - self.start, 1)
        # If the storage fails, keep the last count: the run reports that error
        # itself, and its clock entry must never hide it.
        with contextlib.suppress(Exception):
            self.record.finished_after = self.finished()
        self._write()

    def _write(self) -> None:
        payload: list[dict[str, Any]] = [asdict(r) for r in [*self.earlier, self.record]]
        try:
            artifacts.write_json_atomic(self.path, payload)
        except OSError as error:  # a full disk must not stop the sweep over its clock
            if not self.warned:
                print(f"sweeper: warning: cannot write {self.path}: {error}", file=sys.stderr)
                self.warned = True


TIME_LIMIT = "stopped at its time limit"


def time_limit_outcome(seconds: float) -> str:
    """How a run stopped at its time limit ends (its record's ``outcome``)."""
    return f"{TIME_LIMIT} ({format_duration(seconds)})"


def runs_summary(runs: list[RunRecord]) -> str | None:
    """One line for the report: total wall time and the runs it took, and whether
    the last stopped at its time limit."""
    if not runs:
        return None
    total = sum(r.seconds for r in runs)
    text = f"wall time {format_duration(total)} over {len(runs)} run(s) of `sweeper run`"
    if len(runs) > 1:
        text += " (" + ", ".join(format_duration(r.seconds) for r in runs) + ")"
    unseen = sum(1 for r in runs if r.outcome is None)
    if unseen:
        text += f"; {unseen} ended unseen (killed, or running now): counted to its last beat"
    last = runs[-1].outcome
    if isinstance(last, str) and last.startswith(TIME_LIMIT):
        text += f"; the last {last}: the same command again resumes it"
    return text


def format_duration(seconds: float) -> str:
    if 0 < seconds < 1:  # a time limit of a fraction of a second
        return f"{seconds:.2g}s"
    seconds = int(seconds)
    if seconds >= 3600:
        return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m"
    if seconds >= 60:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds}s"
