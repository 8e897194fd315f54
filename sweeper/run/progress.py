"""Live progress of a running sweep.

Each worker keeps ``<sweep>/live/<worker>.json`` up to date (atomically, at
most every ``LIVE_EVERY_S``): the trials it trains, their episodes, steps
and last-100 mean. The driver reads those files and the studies and shows
where the sweep stands: a live panel when its output is a terminal, plain
log lines every ``SWEEPER_PROGRESS_S`` seconds otherwise (CI, ``nohup``).
Workers on other machines show up too when they share the results folder.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from pathlib import Path
from typing import Any

from agents import Budget
from sweeper import settings
from sweeper.results import artifacts
from sweeper.results.history import format_duration
from sweeper.results.layout import LIVE_DIR, WORKER_LOG, live_path
from sweeper.results.leaderboard import params_text
from sweeper.results.standing import Standing, fraction_done, standing
from sweeper.results.study import SEARCH

LIVE_EVERY_S = 2.0
STALE_S = 120.0  # a live file not rewritten for this long belongs to a dead worker
PLAIN_EVERY_S = settings.PROGRESS_S


class LiveStatus:
    """A worker's own progress file: what it trains now."""

    def __init__(self, folder: Path, worker: str, every: float = LIVE_EVERY_S) -> None:
        self.path = live_path(folder, worker)
        self.worker, self.every = worker, every
        self.phase = ""
        self.trials: dict[int, dict[str, Any]] = {}
        self.written = 0.0

    def track(self, phase: str, number: int, label: str, budget: Budget) -> None:
        self.phase = phase
        self.trials[number] = {
            "number": number,
            "label": label,
            "episodes": 0,
            "steps": 0,
            "last100": None,
            "max_steps": budget.max_steps,
            "max_episodes": budget.max_episodes,
        }

    def update(self, number: int, last100: float, episodes: int, steps: int) -> None:
        entry = self.trials.get(number)
        if entry is not None:
            entry.update(last100=last100 if math.isfinite(last100) else None,
                         episodes=episodes, steps=steps)  # fmt: skip
            self.write()

    def drop(self, number: int) -> None:
        if self.trials.pop(number, None) is not None:
            self.write(force=True)

    def write(self, force: bool = False) -> None:
        now = time.time()
        if not force and now - self.written < self.every:
            return
        self.written = now
        record = {"worker": self.worker, "phase": self.phase, "updated": now,
                  "trials": list(self.trials.values())}  # fmt: skip
        # Only a display: a full disk is reported by the writes of the results.
        with contextlib.suppress(OSError):
            artifacts.write_json_atomic(self.path, record)

    def close(self) -> None:
        self.path.unlink(missing_ok=True)


def read_live(folder: Path, now: float | None = None) -> list[dict[str, Any]]:
    """The live records of workers that wrote theirs recently, by worker name."""
    now = time.time() if now is None else now
    records = []
    for path in sorted((folder / LIVE_DIR).glob("*.json")):
        try:
            record = artifacts.read_json(path)
        except (OSError, ValueError):
            continue  # replaced or removed while we looked
        if now - record.get("updated", 0) <= STALE_S:
            records.append(record)
    return records


def worker_line(record: dict[str, Any]) -> str:
    """One line per worker: its trials, their episodes, last-100 means, progress."""
    trials = record["trials"]
    name = f"worker {record['worker']}"
    if not trials:
        return f"{name}: waiting for a trial"
    done = sum(fraction_done(t) for t in trials) / len(trials)
    means = [(t["last100"], t) for t in trials if t["last100"] is not None]
    episodes = [t["episodes"] for t in trials]
    if len(trials) == 1:
        t = trials[0]
        mean = f"{t['last100']:.1f}" if t["last100"] is not None else "-"
        return (f"{name}: {t['label']} (#{t['number']}), episode {t['episodes']}, "
                f"last-100 mean {mean}, {done:.0%} of budget")  # fmt: skip
    numbers = sorted(t["number"] for t in trials)
    line = (f"{name}: {len(trials)} {record['phase']} trials (#{numbers[0]}-#{numbers[-1]}), "
            f"episodes {min(episodes)}-{max(episodes)}")  # fmt: skip
    if means:
        best, best_trial = max(means, key=lambda m: m[0])
        average = sum(m for m, _ in means) / len(means)
        line += (f", last-100 mean {average:.1f} on average, best {best:.1f} "
                 f"(#{best_trial['number']})")  # fmt: skip
    return line + f", {done:.0%} of budget"


def summary_line(s: Standing, eta_s: float | None) -> str:
    parts = [f"{s.phase}: {s.finished}/{s.planned} finished", f"{s.running} running"]
    parts += [f"{n} {what}" for n, what in ((s.pruned, "pruned"), (s.failed, "failed")) if n]
    if s.best is not None:
        params = params_text(s.best.params)
        label = s.best.user_attrs.get("label", f"trial {s.best.number}")
        parts.append(f"best search score {s.best.value:.2f} ({label}: {params})")
    if s.finished < s.planned:
        parts.append(f"ETA {format_duration(eta_s)}" if eta_s is not None else "ETA -")
    return " | ".join(parts)


class EtaClock:
    """Time left in a phase, from rates measured since the display started.

    The phase's rate of budget used (finished trials plus the fraction of
    running ones) gives the time for all its trials. But a phase ends with its
    last trials, often on one worker while the others wait, and the rate of a
    full machine then promises too soon an end. So the time left is never less
    than what the slowest worker needs to finish the trials it holds now, each
    at its own measured rate; a trial that joined too recently to have one
    (workers admit trials into running populations) is given the slowest rate
    of its worker's others.
    """

    def __init__(self) -> None:
        self.start: tuple[float, float, str] | None = None
        self.first_seen: dict[tuple[str, int], tuple[float, float]] = {}

    def eta(self, s: Standing, live: list[dict[str, Any]], now: float) -> float | None:
        if self.start is None or self.start[2] != s.phase:
            self.start = (now, s.done_units, s.phase)
            self.first_seen = {}
        estimates = [rate_left(self.start[:2], (now, s.done_units), s.planned)]
        for record in live:
            if record.get("phase") == s.phase and record["trials"]:
                estimates.append(self.population_left(record, now))
        known = [e for e in estimates if e is not None]
        return max(known) if known else None

    def population_left(self, record: dict[str, Any], now: float) -> float | None:
        """Time until this worker's trials are through their budgets (its slowest)."""
        readings = []
        for trial in record["trials"]:
            done = fraction_done(trial)
            first = self.first_seen.setdefault((record["worker"], trial["number"]), (now, done))
            elapsed, progress = now - first[0], done - first[1]
            rate = progress / elapsed if elapsed >= 5 and progress > 0 else None
            readings.append((1.0 - done, rate))
        rates = [rate for _, rate in readings if rate is not None]
        if not rates:
            return None
        return max(left / (rate or min(rates)) for left, rate in readings)


def rate_left(first: tuple[float, float], last: tuple[float, float], total: float) -> float | None:
    """Time to reach ``total`` at the rate between two (time, amount done) readings."""
    elapsed, progress = last[0] - first[0], last[1] - first[1]
    if elapsed < 5 or progress <= 0:
        return None
    return max(0.0, total - last[1]) * elapsed / progress


class ProgressDisplay:
    """Draws a running sweep's progress: a live panel on a terminal, log lines otherwise.

    ``phases`` are (name, planned trials, study) for the search and re-runs;
    ``tick()`` is called about once a second by the driver. ``unit_steps``: the
    env steps a search trial spends on average under its pruner, if it has one
    that stops a known share (``Pruner.expected_steps``); the ETA then counts env
    steps, and is not held up by the slowest worker's trials, most of which its
    pruner will stop.
    """

    def __init__(self, folder: Path, phases: list[tuple[str, int, Any]],
                 interactive: bool | None = None,
                 unit_steps: float | None = None) -> None:  # fmt: skip
        self.folder, self.phases = folder, phases
        self.unit_steps = unit_steps
        self.interactive = sys.stdout.isatty() if interactive is None else interactive
        self.every = 2.0 if self.interactive else PLAIN_EVERY_S
        self.clock = EtaClock()
        self.shown = time.monotonic()
        self.live = None
        self.console = None

    @property
    def worker_log(self) -> Path | None:
        """Where workers write their output: a file while the panel owns the terminal."""
        return self.folder / WORKER_LOG if self.interactive else None

    def __enter__(self) -> ProgressDisplay:
        self.lines()  # starts the ETA clock at the run's start
        if self.interactive:
            from rich.console import Console
            from rich.live import Live

            self.console = Console()
            self.live = Live(self.render(), console=self.console, refresh_per_second=1)
            self.live.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self.live is not None:
            self.live.update(self.render())
            self.live.__exit__(None, None, None)
            self.live = None

    def log(self, message: str) -> None:
        if self.console is not None:
            self.console.print(message, markup=False, highlight=False)
        else:
            print(message, flush=True)

    def lines(self) -> list[str]:
        live = read_live(self.folder)
        now = time.time()
        current = search = None
        for name, planned, study in self.phases:
            pruned = self.unit_steps if name == SEARCH else None
            s = standing(name, planned, study.get_trials(deepcopy=False), live, pruned)
            search = search or s
            if planned or s.planned:
                current = s
                if s.finished < s.planned:
                    break
        if current is None:
            return ["starting"]
        current.best = search.best  # in the re-runs too: the search's best stays the news
        floor = self.unit_steps is None or current.phase != SEARCH
        lines = [summary_line(current, self.clock.eta(current, live if floor else [], now))]
        lines += [worker_line(r) for r in live]
        return lines

    def render(self):
        from rich.text import Text

        lines = self.lines()
        if self.worker_log is not None:
            lines.append(f"worker output: {self.worker_log}")
        return Text("\n".join(lines))

    def tick(self) -> None:
        now = time.monotonic()
        if now - self.shown < self.every:
            return
        self.shown = now
        if self.live is not None:
            self.live.update(self.render())
        else:
            lines = self.lines()
            print(f"[progress] {lines[0]}", *(f"  {line}" for line in lines[1:]), sep="\n",
                  flush=True)  # fmt: skip
