"""The Python API, for notebooks and scripts: the functions ``sweeper run`` and
``sweeper report`` are made of, without the command line.

    from sweeper import api

    space = api.load("random_dqn")             # a shipped name, a YAML file, or a dict
    sweep = api.run(space, workers=2)          # runs (or resumes) it, draws its plots
    sweep.leaderboard()                        # pandas DataFrame, the report's table
    sweep.trials()                             # every search trial, best first
    sweep.curves(3)                            # {"scores": array, "losses": ..., "eval": ...}
    api.open_sweep("random_dqn").leaderboard() # a sweep run earlier, or elsewhere
    api.create("random_dqn", storage=url)      # a sweep for workers elsewhere; runs nothing

Bad input raises the same one-line errors the CLI prints (``SpaceError`` for a
space, ``ValueError`` for a sweep that is not there); nothing is written then.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sweeper.reports.plots import PlotSet, plot_sweep
from sweeper.reports.report import (
    SweepView,
    load_sweep,
    population_files,
    render_report,
    resolve_sweep,
    result_table,
)
from sweeper.results import artifacts, layout
from sweeper.results.leaderboard import search_table
from sweeper.results.study import RERUNS, SEARCH
from sweeper.run.driver import create_sweep, run_sweep
from sweeper.space import Space, load_space, parse_space

RESULTS = Path("results")


def load(source: str | Path | Mapping[str, Any], *, name: str | None = None) -> Space:
    """A space, checked: a shipped space's name, a YAML file, or the same keys as a
    dict (``name`` names a dict's sweep when it has no ``name:`` key)."""
    if isinstance(source, Mapping):
        return parse_space(dict(source), source="<dict>", default_name=name or "sweep",
                           check_memory=True)  # fmt: skip
    return load_space(str(source))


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
        search trials before (``table_kind`` says which)."""
        return result_table(self.view, top)[1]

    @property
    def table_kind(self) -> str:
        """ "leaderboard" or "search": what ``leaderboard()`` holds now."""
        return result_table(self.view)[0]

    def trials(self) -> pd.DataFrame:
        """Every completed search trial (a pruned one has no final score), best first."""
        return search_table(self.view.search, self.space, len(self.view.search))

    def curves(self, number: int, *, rerun: bool = False) -> dict[str, np.ndarray]:
        """Trial ``number``'s arrays: ``scores`` (every training episode's return),
        ``losses`` (learners: its mean loss, NaN before learning), ``eval`` (the greedy
        evaluation's returns) and ``checkpoints`` (``[steps, greedy mean]`` rows, for a
        pruned sweep). Files are checked as they are read (``DamagedFile``)."""
        folder = layout.trial_dir(self.folder, RERUNS if rerun else SEARCH, number)
        if not (folder / "result.json").is_file():
            raise ValueError(f"{folder}: not a finished trial")
        curves = {}
        for key in ("scores", "losses", "eval"):
            path = folder / f"{key}.npy"
            if path.exists():
                curves[key] = artifacts.read_array(path)
        checkpoints = artifacts.read_json(folder / "result.json").get("checkpoints") or []
        if checkpoints:
            curves["checkpoints"] = np.asarray(checkpoints, dtype=np.float64)
        return curves

    def lineage(self, number: int) -> pd.DataFrame:
        """A PBT population's lineage (``sampler: pbt``): one row per member and round,
        ``steps``, ``member``, its round ``score`` (NaN at step 0), whom it
        ``copied`` (-1: nobody) and the hyperparameters it trains with from there on."""
        _, lineage = population_files(self.folder, number)
        rows = [{"steps": e["steps"], "member": e["member"],
                 "score": math.nan if e["score"] is None else e["score"],
                 "copied": -1 if e["copied"] is None else e["copied"], **e["params"]}
                for e in lineage]  # fmt: skip
        return pd.DataFrame(rows)

    def report(self, top: int | None = None) -> str:
        """What ``sweeper report`` prints."""
        return render_report(self.view, top)


def run(space: Space | str | Path | Mapping[str, Any], results: str | Path = RESULTS, *,
        storage: str | None = None, workers: int | None = None,
        population: int | None = None, progress: bool | None = False,
        plots: bool = True) -> Sweep:  # fmt: skip
    """Run (or resume) a sweep to its end and return it. ``progress`` draws the
    live panel (False: progress as log lines on stdout; None: the panel when
    stdout is a terminal, as ``sweeper run`` does); ``plots`` draws every picture
    into its ``plots/`` folder. Stopped early, it raises ``SweepStopped``; run
    again, it resumes."""
    if not isinstance(space, Space):
        space = load(space)
    results = Path(results)
    run_sweep(space, results, storage_url=storage, workers=workers, population=population,
              interactive=progress)  # fmt: skip
    view = load_sweep(layout.sweep_dir(results, space.name), storage)
    return Sweep(view, plot_sweep(view) if plots else None)


def create(space: Space | str | Path | Mapping[str, Any], results: str | Path = RESULTS, *,
           storage: str | None = None) -> Sweep:  # fmt: skip
    """Create a sweep without running any trial, for workers that join it from
    elsewhere (``sweeper worker``, a cluster's job array). Again on an existing
    sweep of the same space, it changes nothing."""
    if not isinstance(space, Space):
        space = load(space)
    folder = create_sweep(space, Path(results), storage)
    return Sweep(load_sweep(folder, storage))


def open_sweep(name: str | None = None, results: str | Path = RESULTS, *,
               storage: str | None = None) -> Sweep:  # fmt: skip
    """A sweep run earlier: ``name`` in ``results`` (None: the most recent), or,
    with ``storage``, one this machine has no folder of."""
    results = Path(results)
    if storage is not None and name is not None:
        folder = layout.sweep_dir(results, name)
    else:
        folder = resolve_sweep(results, name)
    return Sweep(load_sweep(folder, storage))
