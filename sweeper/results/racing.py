"""Racing the leaderboard's re-runs: seeds go where the ranking is still open.

A space's ``leaderboard.race`` (``Race``: ``max_seeds``, ``confidence``,
``round``) turns the fixed re-runs into rounds. Round 1 is the fixed one: each
of the top configurations gets ``leaderboard.seeds`` seeds. After each round,
``decide``:

1. the leader is the racer with the highest mean over its runs so far (equal
   means: the higher-ranked one);
2. every other racer whose mean is separated from the leader's at
   ``confidence`` (the interval of the difference, Welch's t, excludes 0:
   ``intervals.separated``, the test behind the report's "tied") is dropped;
3. the race stops when the leader is the last racer (``SEPARATED``), or when
   the racers have ``max_seeds`` runs (``MAX_SEEDS``); otherwise each racer
   gets ``round`` more seeds, up to ``max_seeds``.

This is F-race's scheme (Birattari et al. 2002, as in irace) and SMAC's
intensification, with two deliberate differences. F-race blocks runs on shared
problem instances and tests with Friedman's rank test; a re-run's seed is
its own here (only its evaluation episodes are shared), so the test is the
pairwise one the report itself uses, and a configuration the report calls
tied is never one the race dropped. And nothing here corrects for looking
after every round: docs/STATISTICS.md measures what that costs on a pool of
20-seed configurations.

After the ranking, ``leaderboard.confirm`` fresh seeds go to the leader and
to every racer still tied with it: seeds that chose nothing, so their mean
carries no winner's curse. A fixed leaderboard (no race) with ``confirm`` is
one round and its confirmation.

Everything here is a function of the re-runs' records (``rank``, ``run``,
``round``, ``confirm``) alone, so every worker that looks decides the same:
the next round is queued once, under the sweep lock, by whoever finds the
last one finished (``sweeper.results.leaderboard.queue_leaderboard_round``).
The coverage study in ``bench/trust.py`` calls the same ``decide``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from optuna.trial import FrozenTrial, TrialState

from sweeper.results import intervals
from sweeper.space import Space

SEPARATED = "separated"
MAX_SEEDS = "max_seeds"
FIXED = "fixed"  # a leaderboard without a race: one round


@dataclass(frozen=True)
class Step:
    """What one look at the runs decided."""

    leader: int | None  # None: no racer has a score yet
    dropped: tuple[int, ...]  # separated from the leader: out of the race
    racing: tuple[int, ...]  # still in it, the leader among them, by rank
    stop: str | None  # SEPARATED, MAX_SEEDS, FIXED; None: another round


def decide(runs: Mapping[int, Sequence[float]], racing: Sequence[int], seeds: int,
           max_seeds: int, confidence: float) -> Step:  # fmt: skip
    """The racers (configurations by rank) after a round, from every run each has
    so far (NaN: a run without a score); ``seeds``: the runs each racer has had."""
    means = {conf: _mean(runs.get(conf, ())) for conf in racing}
    scored = [conf for conf in racing if math.isfinite(means[conf])]
    if not scored:
        return Step(None, (), tuple(racing), MAX_SEEDS if seeds >= max_seeds else None)
    leader = min(scored, key=lambda conf: (-means[conf], conf))
    best = runs[leader]
    dropped = tuple(conf for conf in racing if conf != leader
                    and intervals.separated(best, runs.get(conf, ()), confidence))  # fmt: skip
    left = tuple(conf for conf in racing if conf not in dropped)
    stop = SEPARATED if left == (leader,) else MAX_SEEDS if seeds >= max_seeds else None
    return Step(leader, dropped, left, stop)


def _mean(values: Sequence[float]) -> float:
    runs = intervals.finite(values)
    return float(runs.mean()) if runs.size else math.nan


@dataclass(frozen=True)
class Due:
    """A re-run to queue: configuration ``conf``'s run ``run`` in round ``round``."""

    conf: int
    run: int
    round: int
    confirm: bool = False


@dataclass(frozen=True)
class Standing:
    """Where a leaderboard's rounds stand, replayed from its re-runs."""

    steps: tuple[Step, ...]  # one per finished ranking round
    rounds: int  # ranking rounds queued
    seeds: dict[int, int]  # ranking runs queued per configuration
    dropped_in: dict[int, int]  # configuration -> the round after which it was dropped
    due: tuple[Due, ...]  # what to queue now (nothing while a round runs)
    confirmed: tuple[int, ...]  # configurations given confirmation seeds

    @property
    def stop(self) -> str | None:
        """Why the ranking ended; None while it goes on."""
        return self.steps[-1].stop if len(self.steps) == self.rounds and self.steps else None

    @property
    def over(self) -> bool:
        """The ranking ended and its confirmation (if any) is queued: nothing is due."""
        return self.stop is not None and not self.due


def attrs_round(trial: FrozenTrial) -> int:
    return int(trial.user_attrs.get("round", 1))


def is_confirmation(trial: FrozenTrial) -> bool:
    return bool(trial.user_attrs.get("confirm", False))


def ranking_scores(trials: Sequence[FrozenTrial], upto: int | None = None) -> dict[int, list]:
    """Each configuration's ranking runs' scores (NaN: no score yet or none ever), in
    run order; ``upto``: the rounds up to that one only."""
    scores: dict[int, dict[int, float]] = {}
    for trial in trials:
        if "rank" not in trial.user_attrs or is_confirmation(trial):
            continue
        if upto is not None and attrs_round(trial) > upto:
            continue
        runs = scores.setdefault(trial.user_attrs["rank"], {})
        run = trial.user_attrs["run"]
        value = trial.value if trial.state == TrialState.COMPLETE else None
        if value is not None or run not in runs:
            runs[run] = math.nan if value is None else float(value)
    return {conf: [runs[r] for r in sorted(runs)] for conf, runs in scores.items()}


def standing(trials: Sequence[FrozenTrial], space: Space) -> Standing:
    """Replay the rounds from the re-runs' records: each finished round's decision,
    and what is due now (nothing while any re-run is queued or running)."""
    race = space.leaderboard_race
    ranking = [t for t in trials if "rank" in t.user_attrs and not is_confirmation(t)]
    confirmed = tuple(sorted({t.user_attrs["rank"] for t in trials
                              if "rank" in t.user_attrs and is_confirmation(t)}))  # fmt: skip
    if not ranking:
        return Standing((), 0, {}, {}, (), confirmed)
    rounds = max(attrs_round(t) for t in ranking)
    busy = any(_unfinished(t) for t in trials)
    ranking_busy = any(_unfinished(t) for t in ranking)
    seeds: dict[int, int] = {}
    for trial in ranking:
        conf = trial.user_attrs["rank"]
        seeds[conf] = max(seeds.get(conf, 0), int(trial.user_attrs["run"]))
    steps: list[Step] = []
    dropped_in: dict[int, int] = {}
    for r in range(1, rounds + 1):
        if r == rounds and ranking_busy:
            break
        in_round = sorted({t.user_attrs["rank"] for t in ranking if attrs_round(t) == r})
        upto = ranking_scores(ranking, upto=r)
        had = max(max((int(t.user_attrs["run"]) for t in ranking
                       if attrs_round(t) <= r and t.user_attrs["rank"] == c), default=0)
                  for c in in_round)  # fmt: skip
        if race is None:
            step = decide(upto, in_round, had, had, intervals.CONFIDENCE)
            step = Step(step.leader, step.dropped, step.racing, FIXED)
        else:
            step = decide(upto, in_round, had, race.max_seeds, race.confidence)
        for conf in step.dropped:
            dropped_in.setdefault(conf, r)
        steps.append(step)
    due: tuple[Due, ...] = ()
    if not busy and len(steps) == rounds:
        last = steps[-1]
        if last.stop is None and race is not None:
            due = tuple(Due(conf, run, rounds + 1) for conf in last.racing
                        for run in _next_runs(seeds[conf], race.round, race.max_seeds))  # fmt: skip
        elif last.stop is not None and space.leaderboard_confirm and not confirmed:
            start = space.ranking_seeds
            due = tuple(Due(conf, start + k, rounds + 1, confirm=True) for conf in last.racing
                        for k in range(1, space.leaderboard_confirm + 1))  # fmt: skip
    return Standing(tuple(steps), rounds, seeds, dropped_in, due, confirmed)


def _next_runs(had: int, round_size: int, max_seeds: int) -> range:
    return range(had + 1, min(had + round_size, max_seeds) + 1)


def _unfinished(trial: FrozenTrial) -> bool:
    return trial.state in (TrialState.WAITING, TrialState.RUNNING)


def status(conf: int, now: Standing) -> str:
    """One configuration's place in the race, in words for its row."""
    if conf in now.dropped_in:
        return f"dropped after round {now.dropped_in[conf]}"
    if not now.steps or now.stop is None:
        return "racing"
    last = now.steps[-1]
    if conf == last.leader:
        return "leader"
    return "tied at the end" if conf in last.racing else "-"


def stop_reason(now: Standing, space: Space) -> str:
    """Why the ranking ended (or that it goes on), in words for the report."""
    race = space.leaderboard_race
    if race is None or now.stop is None:
        return "the race goes on" if race is not None else "fixed seeds"
    spent = sum(now.seeds.values())
    full = space.leaderboard_top * race.max_seeds
    rounds = f"{now.rounds} round{'s' * (now.rounds > 1)}, {spent} ranking runs of the {full} "
    rounds += f"that {race.max_seeds} seeds for each would take"
    if now.stop == SEPARATED:
        return (
            f"stopped: rank 1 was separated from every other configuration at "
            f"{race.confidence:.0%} ({rounds})"
        )
    tied = [c for c in now.steps[-1].racing if c != now.steps[-1].leader]
    return (
        f"stopped: max_seeds ({race.max_seeds}) reached with {len(tied)} configuration"
        f"{'s' * (len(tied) != 1)} still tied with the leader ({rounds})"
    )


def confirmation_scores(trials: Sequence[FrozenTrial]) -> dict[int, np.ndarray]:
    """Each confirmed configuration's confirmation scores (finished ones)."""
    scores: dict[int, list[float]] = {}
    for trial in trials:
        done = trial.state == TrialState.COMPLETE and trial.value is not None
        if "rank" in trial.user_attrs and is_confirmation(trial) and done:
            scores.setdefault(trial.user_attrs["rank"], []).append(float(trial.value))
    return {conf: np.asarray(values) for conf, values in scores.items()}
