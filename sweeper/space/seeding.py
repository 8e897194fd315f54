"""Every random number of a sweep derives from the sweep seed.

A trial's seed is a function of (sweep seed, slot), never of its Optuna trial
number, of time or of which worker ran it, so the same sweep run twice gives
the same numbers. A slot is the place 0..N-1 a planned trial holds
(``user_attrs["slot"]``); a retried, recovered or resumed trial keeps its slot
but gets a new trial number. In a sweep run straight through, trial ``n``
holds slot ``n``.
"""

from __future__ import annotations

from agents.base import derive_seed

# A run seed, as trials get them (derive_seed) and `sweeper train --seed` takes them.
MAX_SEED = 2**32 - 1
# Streams, so that no two uses of the sweep seed ever collide.
TRIAL, EVAL, SAMPLER, RERUN, RERUN_EVAL, CHECKPOINT_EVAL, POPULATION = range(7)


def trial_seed(sweep_seed: int, slot: int) -> int:
    """The run seed of the search trial in ``slot``."""
    return derive_seed(sweep_seed, TRIAL, slot)


def trial_seeds(sweep_seed: int, slot: int, count: int) -> tuple[int, ...]:
    """The run seeds of the search trial in ``slot`` trained on ``count`` seeds
    (``seeds_per_trial``): the first is ``trial_seed``'s, so one seed a trial
    trains what it always did."""
    more = (derive_seed(sweep_seed, TRIAL, slot, index) for index in range(1, count))
    return (trial_seed(sweep_seed, slot), *more)


def sampler_seed(sweep_seed: int, slot: int) -> int:
    """The seed of the sampler that draws the search trial in ``slot``."""
    return derive_seed(sweep_seed, SAMPLER, slot)


def search_eval_seed(sweep_seed: int) -> int:
    """All search trials are evaluated on the same episodes (common random numbers)."""
    return derive_seed(sweep_seed, EVAL)


def checkpoint_eval_seed(sweep_seed: int) -> int:
    """The pruner's greedy evaluations during training: the same episodes for every
    trial at every checkpoint, and not the final evaluation's."""
    return derive_seed(sweep_seed, CHECKPOINT_EVAL)


def rerun_seed(sweep_seed: int, source_slot: int, run: int) -> int:
    """Leaderboard re-run ``run`` (1..seeds) of the configuration whose best search
    trial holds ``source_slot``: the slot, not that trial's number, so a sweep
    whose trials were retried or resumed re-runs on the seeds of one run straight
    through."""
    return derive_seed(sweep_seed, RERUN, source_slot, run)


def rerun_eval_seed(sweep_seed: int, run: int) -> int:
    """Leaderboard re-runs are evaluated on fresh episodes, not the ones the search
    selected on, so the leaderboard carries no selection bias from evaluation.
    Run k of every configuration meets the same episodes; runs differ, so a
    deterministic policy (a heuristic) still shows its spread over episodes."""
    return derive_seed(sweep_seed, RERUN_EVAL, run)


def population_seed(sweep_seed: int, slot: int) -> int:
    """A PBT population's own draws (whom to copy, how to explore) and its rounds'
    evaluation episodes (``agents.pbt.PBTPlan.seed``)."""
    return derive_seed(sweep_seed, POPULATION, slot)
