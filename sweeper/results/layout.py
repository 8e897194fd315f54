"""The results folder's layout: every name in it, and the paths built from them.

The one place that says what is where, for the code that runs a sweep and the
code that reads it back alike, down to each trial's folder; what a trial's folder
holds (the names of its files, their writing and their reading) is
``sweeper.results.trial_files``. ``results/<sweep>/`` holds::

    sweep.json                 the resolved space the sweep was created from
    journal.log                Optuna journal storage (the default storage)
    journal.damaged.log        lines of a damaged journal, set aside (sweeper.results.journal)
    trials/<number>/           one search trial: its files (sweeper.results.trial_files),
                               scores.npy, config.json, result.json..., and a PBT
                               population's lineage.json and members/<k>/, a
                               trial of several seeds' seeds/<i>/
    reruns/<number>/           one leaderboard re-run, same files
    populations/<slot>.pt      a training PBT population's last round (agents.pbt),
                               which a resumed or retried trial goes on from
    leaderboard.csv            the top configurations over several seeds
    runs.json                  every `sweeper run` of the sweep: its wall time
    plots/                     PNGs (sweeper.reports.plots)
    tensorboard/<phase>/<number>/  TensorBoard events of each trial (sweeper.results.tensorboard)
    report.html                one self-contained page (sweeper.reports.page)
    videos/                    MP4s of `sweeper replay --video`
    live/<worker>.json         what each running worker trains now (sweeper.run.progress)
    workers.log                the workers' output while the live panel has the terminal
    .driver.lock .claim.lock .journal.lock .journal-reserve   coordination (sweeper.results.locks)

Every path a command writes goes through ``sweeper.results.artifacts.sweep_path``,
which keeps it inside the results folder.
"""

from __future__ import annotations

from pathlib import Path

from sweeper.results.artifacts import sweep_path

SWEEP_RECORD = "sweep.json"
JOURNAL_FILE = "journal.log"
DAMAGED_FILE = "journal.damaged.log"
TRIALS_DIR = {"search": "trials", "reruns": "reruns"}  # by phase
LEADERBOARD_CSV = "leaderboard.csv"
RUNS_JSON = "runs.json"
PLOTS_DIR = "plots"
POPULATIONS_DIR = "populations"
TENSORBOARD_DIR = "tensorboard"
PAGE = "report.html"
VIDEOS_DIR = "videos"
LIVE_DIR = "live"
WORKER_LOG = "workers.log"
DRIVER_LOCK = ".driver.lock"
CLAIM_LOCK = ".claim.lock"
JOURNAL_LOCK = ".journal.lock"
JOURNAL_RESERVE = ".journal-reserve"  # room kept for the journal's last words on a full disk

# What a run writes in the sweep's folder (besides files it replaces atomically,
# which replace a symlink rather than write through it).
RUN_WRITES = (*TRIALS_DIR.values(), POPULATIONS_DIR, PLOTS_DIR, TENSORBOARD_DIR, LIVE_DIR,
              WORKER_LOG, JOURNAL_FILE, DAMAGED_FILE, JOURNAL_RESERVE, JOURNAL_LOCK, CLAIM_LOCK,
              DRIVER_LOCK)  # fmt: skip
# The folders a run makes files in, checked before it starts: each must be a folder
# (or not there yet), and none may lead out of the results folder.
RUN_DIRS = (*TRIALS_DIR.values(), POPULATIONS_DIR, PLOTS_DIR, LIVE_DIR, TENSORBOARD_DIR,
            *(f"{TENSORBOARD_DIR}/{phase}" for phase in TRIALS_DIR),
            *(f"{PLOTS_DIR}/{folder}" for folder in TRIALS_DIR.values()))  # fmt: skip


def sweep_dir(results_root: Path, name: str) -> Path:
    """``results_root/name``, refusing names that would land outside it."""
    root = results_root.resolve()
    target = (root / name).resolve()
    if target.parent != root:
        raise ValueError(f"sweep name {name!r} would write outside {results_root}")
    return target


def trial_dir(sweep: Path, phase: str, number: int) -> Path:
    """The folder of trial ``number`` of ``phase`` (search or re-runs)."""
    return sweep_path(sweep, TRIALS_DIR[phase], str(number))


def population_checkpoint(sweep: Path, slot: int) -> Path:
    """The last round of the PBT population in search slot ``slot``. Its folder is
    confined to the sweep; the file itself may be a symlink, which is never
    followed: its reader sets it aside (``sweeper.run.populations``) and an
    atomic write replaces the link, never what it points to."""
    return sweep_path(sweep, POPULATIONS_DIR) / f"{slot}.pt"


def tensorboard_dir(sweep: Path, phase: str, number: int) -> Path:
    """The TensorBoard run of trial ``number`` of ``phase``."""
    return sweep_path(sweep, TENSORBOARD_DIR, phase, str(number))


def live_path(sweep: Path, worker: str) -> Path:
    """The live status file of ``worker`` (``host:pid``)."""
    return sweep / LIVE_DIR / (worker.replace(":", "-").replace("/", "-") + ".json")
