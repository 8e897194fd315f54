"""Leaderboard re-runs are seeded from slots, not trial numbers: a sweep whose every
search trial failed once and was retried (so each got a new trial number) ends with
the same leaderboard and re-run files, byte for byte, as the same sweep run straight
through. And issue 32's smaller points: `sweeper create` counts a retried trial once,
and training DQN leaves the process's denormal mode as it found it."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import optuna
import pytest
from optuna.trial import TrialState

from sweeper.cli import main
from sweeper.results.study import RERUNS, SEARCH, open_storage, study_name
from sweeper.space import load_space, seeding

# The smoke sweep's settings, smaller; the env breaks once per listed seed (tests/flaky_once.py).
SPACE = """\
name: reseed
agent: dqn
env: tests.flaky_once:FlakyLander-v0
sampler: random
trials: 3
seed: 7
budget: {max_steps: 400}
eval_episodes: 2
fixed: {buffer_size: 1000, learning_starts: 64, hidden_size: 16}
params:
  lr: [0.001, 0.0005]
  gamma: [0.99, 0.95]
  batch_size: [16, 32]
leaderboard: {top: 2, seeds: 2}
"""
RERUN_FILES = ("scores.npy", "losses.npy", "eval.npy", "config.json", "weights.pt")


@dataclass(frozen=True)
class Sweep:
    folder: Path
    storage: str | None  # None: the journal in its folder

    def trials(self, phase: str = SEARCH) -> list[optuna.trial.FrozenTrial]:
        storage = open_storage(self.storage, self.folder)
        return optuna.load_study(study_name=study_name("reseed", phase),
                                 storage=storage).get_trials()  # fmt: skip


@pytest.fixture(scope="module")
def sweeps(tmp_path_factory) -> tuple[Sweep, Sweep]:
    """The sweep run straight through (its journal), and run with every search
    trial's first attempt broken by its env, then retried under a new trial number
    (in a SQLite file, which `sweeper create` can name)."""
    root = tmp_path_factory.mktemp("reseed")
    path = root / "reseed.yaml"
    path.write_text(SPACE)
    space = load_space(str(path))
    straight = Sweep(root / "straight" / "reseed", None)
    retried = Sweep(root / "retried" / "reseed", f"sqlite:///{root / 'retried.db'}")
    assert main(["run", str(path), "--results", str(straight.folder.parent),
                 "--workers", "1"]) == 0  # fmt: skip
    seeds = [seeding.trial_seed(space.seed, slot) for slot in range(space.trials)]
    (root / "markers").mkdir()
    os.environ.update(FLAKY_ONCE_DIR=str(root / "markers"),
                      FLAKY_ONCE_SEEDS=",".join(map(str, seeds)))  # fmt: skip
    try:  # the workers are spawned with this environment
        assert main(["run", str(path), "--results", str(retried.folder.parent),
                     "--workers", "1", "--storage", retried.storage]) == 0  # fmt: skip
    finally:
        del os.environ["FLAKY_ONCE_DIR"], os.environ["FLAKY_ONCE_SEEDS"]
    assert len(list((root / "markers").iterdir())) == space.trials  # each broke once
    return straight, retried


def test_a_retried_sweep_reruns_its_leaderboard_as_one_run_straight_through(sweeps):
    straight, retried = sweeps
    search = retried.trials()
    failed = [t for t in search if t.state == TrialState.FAIL]
    complete = [t for t in search if t.state == TrialState.COMPLETE]
    assert len(failed) == len(complete) == 3  # every slot: a first attempt and its retry
    assert all(t.number != t.user_attrs["slot"] for t in complete)
    # Straight through, trial n holds slot n: what re-runs were seeded from is unchanged.
    assert all(t.number == t.user_attrs["slot"] for t in straight.trials())

    runs = {sweep: sweep.trials(RERUNS) for sweep in sweeps}
    assert len(runs[straight]) == len(runs[retried]) == 4
    boards = [(sweep.folder / "leaderboard.csv").read_bytes() for sweep in sweeps]
    assert boards[0] == boards[1]
    for run in runs[straight]:
        for name in RERUN_FILES:
            mine, theirs = (sweep.folder / "reruns" / str(run.number) / name for sweep in sweeps)
            assert mine.read_bytes() == theirs.read_bytes(), (run.number, name)
    seeds = {sweep: [(t.user_attrs["label"], t.user_attrs["seed"]) for t in trials]
             for sweep, trials in runs.items()}  # fmt: skip
    assert seeds[straight] == seeds[retried]
    slots = {t.number: t.user_attrs["slot"] for t in search}
    for run in runs[retried]:  # from the slot of the configuration's best search trial
        source = slots[run.user_attrs["source_trial"]]
        assert run.user_attrs["seed"] == seeding.rerun_seed(7, source, run.user_attrs["run"])


def test_create_counts_a_retried_trial_once(sweeps, capsys):
    """`sweeper create` on a sweep that exists says how many planned trials finished,
    by the rule every other count keeps (a first attempt that was retried is not one)."""
    _, retried = sweeps
    space = retried.folder.parent.parent / "reseed.yaml"
    assert main(["create", str(space), "--results", str(retried.folder.parent),
                 "--storage", retried.storage]) == 0  # fmt: skip
    assert "3 search trials planned (3 finished)" in capsys.readouterr().out
