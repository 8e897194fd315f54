"""The sweep driver: search phase, then leaderboard phase, each run by worker processes.

    space --> search study --(workers)--> trials/<n>/ --> top N configs
          --> re-run study --(workers)--> reruns/<n>/ --> leaderboard.csv

Running the same command again resumes: finished trials stay finished, queued
and unfinished ones are run, and the total stays as planned.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path

import optuna
import pandas as pd
from joblib import Parallel, delayed
from optuna.trial import TrialState

from agents import get_agent
from sweeper import artifacts
from sweeper.leaderboard import leaderboard, queue_reruns
from sweeper.locks import driver_lock, sweep_lock
from sweeper.space import SearchSpace
from sweeper.study import (
    RERUNS,
    SEARCH,
    make_pruner,
    open_storage,
    redact,
    resolve_storage,
    storage_record,
)
from sweeper.worker import Phase, WorkerJob, counts_towards_plan, fail_and_retry, run_worker

SWEEP_RECORD = "sweep.json"
# Trials one worker trains side by side (agents that support populations).
# 32 is where throughput stops growing (docs/PERFORMANCE.md: the K=128 mix is
# no faster); TPE learns from finished trials, so it gets smaller populations.
DEFAULT_POPULATION = {"random": 32, "grid": 32, "tpe": 16}
LEADERBOARD_CSV = "leaderboard.csv"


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


def prepare_sweep(
    space: SearchSpace, results_root: Path, storage_url: str | None
) -> tuple[Path, str | None]:
    """Create the sweep's folder and record, or check that an existing one matches
    (same space, same storage). Returns the folder and the storage URL to use."""
    folder = sweep_dir(results_root, space.name)
    resolved = json.loads(json.dumps(space.to_dict()))
    record_path = folder / SWEEP_RECORD
    if record_path.exists():
        record = artifacts.read_json(record_path)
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
        return folder, storage_url
    folder.mkdir(parents=True, exist_ok=True)
    artifacts.write_json_atomic(
        record_path,
        {
            "space": resolved,
            "source_file": space.source_file,
            "storage": storage_record(storage_url),
        },
    )
    return folder, storage_url


def create_studies(phases: list[Phase]) -> None:
    for phase in phases:
        optuna.create_study(
            study_name=phase.study_name,
            storage=open_storage(phase.storage_url, phase.sweep_dir),
            direction="maximize",
            pruner=make_pruner(phase.space.pruner),
            load_if_exists=True,
        )


def recover_orphans(phase: Phase) -> int:
    """Trials left RUNNING by an earlier run that died: fail them and queue retries.

    Only safe while this driver owns the sweep (the driver lock), i.e. for
    the local journal storage where no other machine runs trials."""
    study = phase.open_study()
    with sweep_lock(phase.sweep_dir):
        orphans = study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
        for trial in orphans:
            fail_and_retry(study, trial, "left RUNNING by an earlier run that stopped")
    return len(orphans)


def remaining_work(phase: Phase) -> int:
    trials = phase.open_study().get_trials(deepcopy=False)
    queued = sum(1 for t in trials if t.state == TrialState.WAITING)
    taken = sum(1 for t in trials if counts_towards_plan(t))
    return queued + max(0, phase.planned_new - taken)


def run_phase(phase: Phase, workers: int, device: str, population: int = 1) -> None:
    """Run ``workers`` worker processes on the phase until its work is done; each
    trains up to ``population`` trials at once (for agents that can)."""
    remaining = remaining_work(phase)
    count = min(workers, remaining)
    if count == 0:
        return
    if not all(get_agent(agent).train_population for agent in phase.space.agents):
        population = 1  # agents that train one run at a time: claim one at a time
    quota = math.ceil(remaining / count)
    jobs = [
        WorkerJob(phase, device, worker=i, population=population, quota=quota) for i in range(count)
    ]
    Parallel(n_jobs=count, backend="loky")(delayed(run_worker)(job) for job in jobs)


def run_sweep(
    space: SearchSpace,
    results_root: Path,
    *,
    storage_url: str | None = None,
    workers: int | None = None,
    population: int | None = None,
    device: str = "cpu",
    log: Callable[[str], None] = print,
) -> pd.DataFrame | None:
    """Run (or resume) a whole sweep; returns the leaderboard, if the space has one."""
    folder, storage_url = prepare_sweep(space, results_root, storage_url)
    workers = workers or default_workers()
    population = population or DEFAULT_POPULATION[space.sampler]
    search = Phase(SEARCH, space, folder, storage_url)
    reruns = Phase(RERUNS, space, folder, storage_url)
    with driver_lock(folder):
        create_studies([search, reruns])
        if storage_url is None:
            recovered = recover_orphans(search) + recover_orphans(reruns)
            if recovered:
                log(
                    f"recovered {recovered} trial(s) left running by an earlier run; "
                    "each is queued again with the same parameters and seed"
                )
        log(
            f"sweep {space.name}: {space.trials} trials ({space.sampler} sampler, seed "
            f"{space.seed}), {workers} worker(s) training up to {population} at once, "
            f"storage {redact(storage_url)}, in {folder}"
        )
        run_phase(search, workers, device, population)
        if space.leaderboard_top == 0:
            return None
        rerun_study, search_study = reruns.open_study(), search.open_study()
        with sweep_lock(folder):
            queued = queue_reruns(rerun_study, search_study, space)
        if queued:
            log(
                f"leaderboard: re-running the top {space.leaderboard_top} configurations "
                f"with {space.leaderboard_seeds} fresh seeds each ({queued} runs)"
            )
        run_phase(reruns, workers, device, population)
        board = leaderboard(search_study.get_trials(), rerun_study.get_trials(), space)
        write_leaderboard(folder, board)
        return board


def write_leaderboard(folder: Path, board: pd.DataFrame) -> Path:
    path = folder / LEADERBOARD_CSV
    artifacts.write_file_atomic(path, board.to_csv(index=False).encode())
    return path
