"""How long a sweep has run: one record per ``sweeper run`` of it, in ``runs.json``.

A sweep that was stopped and resumed took the sum of its runs' times, which
no single log shows; ``sweeper report`` prints that sum. Each record holds
when the run started, how long it ran, how it ended and how many trials
were finished before and after it. The record is rewritten (atomically)
every ``BEAT_S`` seconds while the run lasts, so a run that was killed
outright (SIGKILL, a power cut) still counts up to its last beat; its
``outcome`` stays ``None``.
"""

from __future__ import annotations

import contextlib
import datetime as dt
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sweeper import artifacts
from sweeper.progress import format_duration

RUNS_JSON = "runs.json"
BEAT_S = 30.0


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
    return [RunRecord(**entry) for entry in artifacts.read_json(path)]


class RunLog:
    """The record of the current run, kept up to date in ``runs.json``.

    ``finished()`` counts the sweep's finished trials (search and re-runs)."""

    def __init__(self, folder: Path, finished: Callable[[], int], workers: int) -> None:
        self.path, self.finished = folder / RUNS_JSON, finished
        self.warned = False
        self.earlier = read_runs(folder)
        self.start = time.monotonic()
        self.last_beat = self.start
        now = dt.datetime.now(dt.UTC).isoformat(timespec="seconds")
        count = finished()
        self.record = RunRecord(now, 0.0, None, count, count, workers)
        self._write()

    def beat(self) -> None:
        """Called often; writes at most every ``BEAT_S`` seconds."""
        if time.monotonic() - self.last_beat >= BEAT_S:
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


def runs_summary(runs: list[RunRecord]) -> str | None:
    """One line for the report: total wall time and the runs it took."""
    if not runs:
        return None
    total = sum(r.seconds for r in runs)
    text = f"wall time {format_duration(total)} over {len(runs)} run(s) of `sweeper run`"
    if len(runs) > 1:
        text += " (" + ", ".join(format_duration(r.seconds) for r in runs) + ")"
    unseen = sum(1 for r in runs if r.outcome is None)
    if unseen:
        text += f"; {unseen} ended unseen (killed, or running now): counted to its last beat"
    return text
