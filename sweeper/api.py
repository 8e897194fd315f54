"""The Python API, for notebooks and scripts: the functions ``sweeper run`` and
``sweeper report`` are made of, without the command line.

    from sweeper import api

    space = api.load("random_dqn")             # a shipped name, a YAML file, or a dict
    sweep = api.run(space, workers=2)          # runs (or resumes) it, draws its plots
    sweep.leaderboard()                        # pandas DataFrame, the report's table
    sweep.trials()                             # every search trial, best first
    sweep.front()                              # the Pareto front (objectives: searches)
    sweep.curves(3)                            # {"scores": array, "losses": ..., "eval": ...}
    api.open_sweep("random_dqn").leaderboard() # a sweep run earlier, or elsewhere
    api.create("random_dqn", storage=url)      # a sweep for workers elsewhere; runs nothing

It works the same from a script with no ``if __name__ == "__main__":`` guard:
the workers ``run`` starts never run the caller's script again (``run``).

Bad input raises the same one-line errors the CLI prints, each a ``ValueError``,
and nothing is written then:

- ``ArgumentError``: an argument of the wrong type or out of its bounds, named
  as the CLI names its flag, with the CLI's bound and words
  (``workers: expected at most 8, got 1000000``);
- ``SpaceError``: a space that is not valid (its file, the key, what was expected);
- ``ValueError`` itself: a sweep, a trial or a PBT population that is not there;
- ``DamagedFile`` (a ``ResultsError``): a results file that is not what it should
  be; ``ResultsUnwritable``: a results folder that cannot be written;
- ``StorageUrlError``, ``StorageMismatch``, ``SweepMismatch``: a storage URL that
  is not one, or a sweep that was made with another storage or space.

``run`` also raises ``SweepStopped`` (Ctrl-C, its time limit, a full disk,
workers that keep dying: run again, it resumes) and ``DriverBusy`` (the sweep is being run by
another process), both ``RuntimeError``. Each of these is importable from here.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from agents.validation import Bool, ConfigError, Positive, Text, bounded, show, show_typed, validate
from sweeper.reports.plots import PlotSet, plot_sweep
from sweeper.reports.report import (
    SweepView,
    load_sweep,
    population_files,
    render_report,
    resolve_sweep,
    result_table,
)
from sweeper.results import layout, trial_files
from sweeper.results.artifacts import DamagedFile, ResultsError
from sweeper.results.folder import ResultsUnwritable, SweepMismatch
from sweeper.results.leaderboard import pareto_table, search_table
from sweeper.results.locks import DriverBusy
from sweeper.results.study import RERUNS, SEARCH, StorageMismatch, StorageUrlError
from sweeper.run.driver import create_sweep, run_sweep
from sweeper.run.supervisor import SweepStopped
from sweeper.space import Space, SpaceError, load_space, parse_space
from sweeper.space.schema import MAX_SEEDS_PER_TRIAL, SideBySide, SweepName, TimeLimit, Workers

__all__ = [
    "RESULTS", "ArgumentError", "DamagedFile", "DriverBusy", "ResultsError",
    "ResultsUnwritable", "SpaceError", "StorageMismatch", "StorageUrlError", "Sweep",
    "SweepMismatch", "SweepStopped", "create", "load", "open_sweep", "run",
]  # fmt: skip

RESULTS = Path("results")
TRIAL_NUMBER = bounded(0)  # Optuna's trial numbers: retries are new trials, so no upper bound


class ArgumentError(ConfigError):
    """An argument that is not what the function takes (a wrong type, a value out
    of its bounds): ``key`` names the argument and ``message`` says what was
    expected, in the words and bounds of the CLI's flag for it."""


def _checked(kind: Any, value: Any, argument: str) -> Any:
    """``value`` as ``kind``, the schema type the CLI checks its flag with
    (``sweeper.space.schema``: ``Workers``...), so each bound stays in one place;
    numeric strings read as numbers, as they do there. ``ArgumentError`` otherwise."""
    try:
        return validate(kind, value)
    except ConfigError as error:
        raise ArgumentError(argument, error.message) from None


def _folder(value: Any, argument: str = "results") -> Path:
    """A folder argument: a ``str`` or a path (``os.PathLike``), as ``Path`` takes it."""
    path = os.fspath(value) if isinstance(value, (str, os.PathLike)) else None
    if not isinstance(path, str):
        raise ArgumentError(argument, f"expected a folder (a str or a Path), got "
                            f"{show_typed(value)}")  # fmt: skip
    if "\0" in path:  # which no file system takes, and os calls refuse with a bare ValueError
        raise ArgumentError(argument, "expected a folder, got a path with a NUL character")
    return Path(path)


def load(source: str | Path | Mapping[str, Any], *, name: str | None = None,
         workers: int | None = None) -> Space:  # fmt: skip
    """A space, checked: a shipped space's name, a YAML file, or the same keys as a
    dict (``name`` names a dict's sweep when it has no ``name:`` key), to be run by
    ``workers`` processes (its memory check counts a PBT population each; None:
    ``run``'s default). ``SpaceError`` for a space that is not valid;
    ``ArgumentError`` for an argument of another kind."""
    name = _checked(SweepName | None, name, "name")
    workers = _checked(Workers | None, workers, "workers")
    if isinstance(source, Mapping):
        return parse_space(dict(source), source="<dict>", default_name=name or "sweep",
                           check_memory=True, workers=workers)  # fmt: skip
    if not isinstance(source, (str, os.PathLike)):
        raise ArgumentError("source", "expected a space's name, a YAML file or a mapping, "
                            f"got {show_typed(source)}")  # fmt: skip
    return load_space(str(source), workers=workers)


def _space(space: Any, workers: int | None = None) -> Space:
    """``run``'s and ``create``'s ``space``: a ``Space``, or what ``load`` takes."""
    if isinstance(space, Space):
        return space
    if not isinstance(space, (str, os.PathLike, Mapping)):
        raise ArgumentError("space", "expected a Space, a space's name, a YAML file or a "
                            f"mapping, got {show_typed(space)}")  # fmt: skip
    return load(space, workers=workers)


@dataclass
class Sweep:
    """A sweep's results as data: its space, trials, leaderboard and curves."""

    view: SweepView
    plots: PlotSet | None = None  # the pictures ``run`` drew, if it drew them

    @property
    def folder(self) -> Path:
        return self.view.folder

    @property
    def space(self) -> Space:
        return self.view.space

    def leaderboard(self, top: int | None = None) -> pd.DataFrame:
        """The report's table: the leaderboard once its re-runs are done, the best
        search trials before (``table_kind`` says which); its first ``top`` rows
        (None: the space's top N), as ``sweeper report --top``."""
        return result_table(self.view, _checked(Positive | None, top, "top"))[1]

    @property
    def table_kind(self) -> str:
        """ "leaderboard" or "search": what ``leaderboard()`` holds now."""
        return result_table(self.view)[0]

    def trials(self) -> pd.DataFrame:
        """Every completed search trial (a pruned one has no final score), best first."""
        return search_table(self.view.search, self.space, len(self.view.search))

    def front(self) -> pd.DataFrame:
        """A multi-objective search's Pareto front (the report's table): the finished
        trials no other beats on every objective; empty for a search of one."""
        if not self.space.objectives:
            return pd.DataFrame()
        return pareto_table(self.view.search, self.space)

    def curves(self, number: int, *, rerun: bool = False,
               seed: int | None = None) -> dict[str, np.ndarray]:  # fmt: skip
        """Trial ``number``'s arrays: ``scores`` (every training episode's return),
        ``losses`` (learners: its mean loss, NaN before learning), ``eval`` (the greedy
        evaluation's returns) and ``checkpoints`` (``[steps, greedy mean]`` rows, for a
        pruned sweep). Of a trial of several seeds (``seeds_per_trial``), ``seed``
        picks one (0 first): its arrays and its own checkpoints; without it, the
        trial's: its first seed's arrays, with the checkpoints its pruner saw (the
        seeds' score together). Files are checked as they are read
        (``DamagedFile``). ``ValueError`` for a trial this sweep has not, or has
        not finished, or a seed it did not train."""
        folder = self._finished(number, RERUNS if _checked(Bool, rerun, "rerun") else SEARCH)
        if seed is not None:
            seeds = len(trial_files.read_result(folder).get("seeds") or [None])
            index = _checked(bounded(0, MAX_SEEDS_PER_TRIAL), seed, "seed")
            if index >= seeds:
                raise ValueError(f"trial {number} has no seed {index}: it trained {seeds} "
                                 f"(seeds 0 to {seeds - 1})")  # fmt: skip
            if seeds > 1:  # one seed's files are the trial's own
                folder = trial_files.seed_dir(folder, index)
        curves = trial_files.read_curves(folder)
        checkpoints = trial_files.read_result(folder).get("checkpoints") or []
        if checkpoints:
            curves["checkpoints"] = np.asarray(checkpoints, dtype=np.float64)
        return curves

    def lineage(self, number: int) -> pd.DataFrame:
        """A PBT population's lineage (``sampler: pbt``): one row per member and round,
        ``steps``, ``member``, its round ``score`` (NaN at step 0), whom it
        ``copied`` (-1: nobody) and the hyperparameters it trains with from there on.
        ``ValueError`` for a sweep without populations, or a trial it has not finished."""
        if self.space.pbt is None:
            raise ValueError(f"sweep {self.space.name} has no PBT populations: its sampler is "
                             f"{self.space.sampler}, not pbt")  # fmt: skip
        number = _checked(TRIAL_NUMBER, number, "number")  # 1.0 is trial 1, as for curves
        self._finished(number, SEARCH)
        _, lineage = population_files(self.folder, number, self.space.pbt.plan)
        rows = [{"steps": e["steps"], "member": e["member"],
                 "score": math.nan if e["score"] is None else e["score"],
                 "copied": -1 if e["copied"] is None else e["copied"], **e["params"]}
                for e in lineage]  # fmt: skip
        return pd.DataFrame(rows)

    def report(self, top: int | None = None) -> str:
        """What ``sweeper report`` prints (``top`` as its ``--top``)."""
        return render_report(self.view, _checked(Positive | None, top, "top"))

    def _finished(self, number: Any, phase: str) -> Path:
        """The folder of finished trial ``number`` of ``phase``: one this view holds
        (``open_sweep`` again for trials finished since), with its ``result.json``."""
        number = _checked(TRIAL_NUMBER, number, "number")
        trials = self.view.search if phase == SEARCH else self.view.reruns
        if not any(t.number == number for t in trials):
            kind = "search trial" if phase == SEARCH else "re-run"
            numbers = f"numbered 0 to {len(trials) - 1}" if trials else "none yet"
            raise ValueError(f"number: sweep {self.space.name} has no {kind} "
                             f"{show(number)} ({numbers})")  # fmt: skip
        folder = layout.trial_dir(self.folder, phase, number)
        if not (folder / trial_files.RESULT).is_file():
            raise ValueError(f"{folder}: not a finished trial")
        return folder


def run(space: Space | str | Path | Mapping[str, Any], results: str | Path = RESULTS, *,
        storage: str | None = None, workers: int | None = None,
        side_by_side: int | None = None, progress: bool | None = False,
        plots: bool = True, population: int | None = None,
        time_limit: float | str | None = None) -> Sweep:  # fmt: skip
    """Run (or resume) a sweep to its end and return it. ``progress`` draws the
    live panel (False: progress as log lines on stdout; None: the panel when
    stdout is a terminal, as ``sweeper run`` does); ``plots`` draws every picture
    into its ``plots/`` folder. ``workers`` and ``side_by_side`` take the bounds of
    ``sweeper run --workers`` and ``--side-by-side`` (``ArgumentError``); ``population``
    is ``side_by_side``'s old name, taken with a ``DeprecationWarning``.
    ``time_limit`` (seconds, or "2h", "90m"...; default: the space's) stops it
    claiming new trials after that long, as ``sweeper run --time-limit``. Stopped
    early, it raises ``SweepStopped`` (its ``code``: 130 interrupted, 75 at the
    time limit); run again, it resumes.

    The workers are fresh processes that never run the calling script again, so
    a script needs no ``if __name__ == "__main__":`` guard (``sweeper.run.supervisor``);
    what they train comes from the space alone."""
    workers = _checked(Workers | None, workers, "workers")
    if population is not None:
        warnings.warn("api.run(population=...) is now side_by_side=...; the old name will go",
                      DeprecationWarning, stacklevel=2)  # fmt: skip
        if side_by_side is None:
            side_by_side = population
    side_by_side = _checked(SideBySide | None, side_by_side, "side_by_side")
    progress = _checked(Bool | None, progress, "progress")
    plots = _checked(Bool, plots, "plots")
    time_limit = _checked(TimeLimit | None, time_limit, "time_limit")
    results, storage = _folder(results), _checked(Text | None, storage, "storage")
    space = _space(space, workers)
    run_sweep(space, results, storage_url=storage, workers=workers, side_by_side=side_by_side,
              interactive=progress, time_limit=time_limit)  # fmt: skip
    view = load_sweep(layout.sweep_dir(results, space.name), storage)
    return Sweep(view, plot_sweep(view) if plots else None)


def create(space: Space | str | Path | Mapping[str, Any], results: str | Path = RESULTS, *,
           storage: str | None = None) -> Sweep:  # fmt: skip
    """Create a sweep without running any trial, for workers that join it from
    elsewhere (``sweeper worker``, a cluster's job array). Again on an existing
    sweep of the same space, it changes nothing."""
    results, storage = _folder(results), _checked(Text | None, storage, "storage")
    folder = create_sweep(_space(space), results, storage)
    return Sweep(load_sweep(folder, storage))


def open_sweep(name: str | None = None, results: str | Path = RESULTS, *,
               storage: str | None = None) -> Sweep:  # fmt: skip
    """A sweep run earlier: ``name`` in ``results`` (None: the most recent), or,
    with ``storage``, one this machine has no folder of. ``ValueError`` for a
    sweep that is not there (or a name that cannot be one's, in the CLI's words)."""
    name = _checked(Text | None, name, "name")  # what it may be: resolve_sweep's rule
    results, storage = _folder(results), _checked(Text | None, storage, "storage")
    if storage is not None and name is not None:
        folder = layout.sweep_dir(results, name)
    else:
        folder = resolve_sweep(results, name)
    return Sweep(load_sweep(folder, storage))
