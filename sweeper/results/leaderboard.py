"""The leaderboard: the best configurations of a search, re-trained over fresh seeds.

Single-seed scores are noisy, so after the search the top N *distinct*
configurations (ranked by their best search score) are re-trained with
``seeds`` new seeds each, as Gülsøy did for its Table I. The re-runs are
trials of a second study, queued once, so any worker on any machine can take
them, each exactly once, and an interrupted leaderboard phase resumes.

A PBT sweep's candidates are its members: each member's schedule (its
hyperparameters round by round, followed back through its copies) is replayed
from scratch on the fresh seeds, with no population around it
(``agents.pbt.replay_schedule``), so that its row stands beside a fixed
configuration's on the same footing.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import optuna
import pandas as pd
from optuna.trial import FrozenTrial, TrialState

from sweeper.results import intervals, pareto, racing
from sweeper.space import Space, seeding


@dataclass(frozen=True)
class Candidate:
    params: dict[str, Any]  # a PBT member's: where it ended
    best: FrozenTrial  # the search trial with the highest score for these params
    trials: int  # search trials that drew these params
    score: float  # its search score (a PBT member's own)
    owner: int  # the slot its re-runs' seeds derive from (a PBT member's own slot)
    label: str
    schedule: dict[str, Any] | None = None  # a PBT member's: start, changes, interval


def slot(trial: FrozenTrial) -> int:
    """The planned place a search trial holds (``sweeper.space.seeding``), which a
    retried or resumed trial keeps; its number, for a trial recorded without one."""
    return int(trial.user_attrs.get("slot", trial.number))


def completed(trials: list[FrozenTrial]) -> list[FrozenTrial]:
    return [
        t
        for t in trials
        if t.state == TrialState.COMPLETE and t.value is not None and math.isfinite(t.value)
    ]


def distinct_configs(trials: list[FrozenTrial]) -> list[Candidate]:
    """Completed trials grouped by their parameters, best group first; ties go
    to the lower slot, so retries and resumes change no order."""
    groups: dict[tuple, list[FrozenTrial]] = {}
    for trial in sorted(completed(trials), key=slot):
        groups.setdefault(tuple(sorted(trial.params.items())), []).append(trial)
    candidates = []
    for key, group in groups.items():
        best = max(group, key=lambda t: t.value)
        label = best.user_attrs.get("label", f"trial {best.number}")
        candidates.append(Candidate(dict(key), best, len(group), best.value, slot(best), label))
    return sorted(candidates, key=lambda c: (-c.score, c.owner))


def candidates(trials: list[FrozenTrial], space: Space) -> list[Candidate]:
    """What a leaderboard re-runs, best first: the distinct configurations of a
    search (of a multi-objective search, those on its Pareto front, by score), or
    a PBT sweep's members with their schedules (``pbt_members``)."""
    if space.pbt is not None:
        return pbt_members(trials, space)
    if space.objectives:
        return distinct_configs(pareto.front(trials, space.objectives))
    return distinct_configs(trials)


def pbt_members(trials: list[FrozenTrial], space: Space) -> list[Candidate]:
    """Every member of the finished PBT populations, best score first (ties to the
    lower slot): its row's params are where it ended (with the start's values
    that PBT never changes, such as the network's size), its re-runs replay its
    schedule. Members whose schedules are the same are one candidate."""
    assert space.pbt is not None
    size, interval = space.pbt.population, space.pbt.plan.interval
    found: dict[str, Candidate] = {}
    for trial in sorted(completed(trials), key=slot):
        for member in trial.user_attrs.get("schedules", []):
            schedule = {"start": member["start"], "changes": member["changes"],
                        "interval": interval}  # fmt: skip
            owner = slot(trial) * size + member["member"]
            here = Candidate({**member["start"], **member["end"]}, trial, 1,
                             member["objective"], owner, member["label"], schedule)  # fmt: skip
            key = json.dumps(schedule, sort_keys=True)
            if key not in found or (-here.score, owner) < (-found[key].score, found[key].owner):
                found[key] = here
    return sorted(found.values(), key=lambda c: (-c.score, c.owner))


def queue_leaderboard_round(rerun_study: optuna.Study, search_study: optuna.Study,
                            space: Space) -> int:  # fmt: skip
    """Queue what the leaderboard needs next, once. Call under the sweep lock.

    The first round: every top configuration's first ``seeds`` re-runs. Then,
    once every queued re-run has finished, whatever ``racing.standing`` says is
    due: a racing round, or the confirmation runs. The first round is queued run
    by run (every configuration's first run, then every second run...), so the
    workers that claim them in turn each get a mix of configurations: queued
    configuration by configuration, one worker took the five runs of the
    slowest ones and trained on alone while the other idled (mountaincar_dqn,
    a gradient step every 4 env steps against every 10). Each re-run's seed
    depends on the slot of its configuration's best search trial and its run
    only (``seeding.rerun_seed``), so neither the order nor a retried or resumed
    trial changes a result. Returns how many were queued (0: none due now)."""
    trials = rerun_study.get_trials(deepcopy=False)
    if trials:
        due = racing.standing(trials, space).due
    else:
        top = min(space.leaderboard_top, len(candidates(search_study.get_trials(), space)))
        due = tuple(racing.Due(conf, run, 1) for run in range(1, space.leaderboard_seeds + 1)
                    for conf in range(1, top + 1))  # fmt: skip
    if not due:
        return 0
    ranked = candidates(search_study.get_trials(deepcopy=False), space)
    for item in due:
        candidate = ranked[item.conf - 1]
        kind = "confirm" if item.confirm else "run"
        rerun_study.enqueue_trial(
            candidate.params,
            user_attrs={
                "seed": seeding.rerun_seed(space.seed, candidate.owner, item.run),
                "rank": item.conf,
                "run": item.run,
                "round": item.round,
                **({"confirm": True} if item.confirm else {}),
                "source_trial": candidate.best.number,
                "search_label": candidate.label,
                "search_score": candidate.score,
                **({"schedule": candidate.schedule} if candidate.schedule else {}),
                "label": f"conf {item.conf} {kind} {item.run}",
            },
        )
    return len(due)


def params_text(params: dict[str, Any]) -> str:
    """``lr=0.0005, gamma=0.99``: parameters as a reader writes them."""
    return ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                     for k, v in params.items())  # fmt: skip


def param_names(space: Space) -> list[str]:
    return [p.name for p in space.hyperparameters]


def leaderboard(
    search_trials: list[FrozenTrial], rerun_trials: list[FrozenTrial], space: Space
) -> pd.DataFrame:
    """One row per configuration: rank, parameters, Run 1..Run S, Average, Std, the
    intervals (``INTERVAL_COLUMNS``), and for a race (``RACE_COLUMNS``) or a
    confirmed leaderboard (``CONFIRM_COLUMNS``) their columns.

    ``Std`` is the sample standard deviation (ddof 1) of the runs that finished.
    A run that diverged or is still missing counts as NaN and is left out of
    the average; ``Runs`` says how many went in. Run 1..Run S are the ranking's
    runs (S: ``space.ranking_seeds``); a confirmation run is in ``Confirm`` alone.
    Rows go by Average; in a race, the configurations still racing at its end
    come first, then those dropped, the later first.
    """
    by_number = {t.number: t for t in search_trials}
    rows: dict[int, dict[str, Any]] = {}
    for trial in rerun_trials:
        if "rank" not in trial.user_attrs:
            continue
        rank = trial.user_attrs["rank"]
        source = by_number.get(trial.user_attrs["source_trial"])
        row = rows.setdefault(rank, _row_start(rank, trial, source, space))
        finished = trial.state == TrialState.COMPLETE and trial.value is not None
        if finished and not racing.is_confirmation(trial):
            row[f"Run {trial.user_attrs['run']}"] = trial.value
            row.setdefault(OBJECTIVE_RUNS, []).append(pareto.vector(trial))
    runs = [f"Run {i}" for i in range(1, space.ranking_seeds + 1)]
    frame = pd.DataFrame(list(rows.values()))
    if frame.empty:
        return pd.DataFrame(columns=["Rank", "Conf.", *param_names(space), *runs, "Average"])
    for column in runs:
        if column not in frame:
            frame[column] = np.nan
    values = frame[runs].astype(float)
    frame["Runs"] = values.notna().sum(axis=1)
    frame["Average"] = values.mean(axis=1)
    frame["Std"] = values.std(axis=1, ddof=1)
    threshold = space.solved_threshold
    frame["Solved"] = frame["Average"] >= threshold if threshold is not None else False
    race = space.leaderboard_race
    now = racing.standing(rerun_trials, space)
    if race is not None:  # the race's order first: its last racers, then the later dropped
        frame["stage"] = [now.rounds + 1 - now.dropped_in.get(c, now.rounds + 1)
                          for c in frame["Conf."]]  # fmt: skip
        order, ascending = ["stage", "Average", "Conf."], [True, False, True]
    else:
        order, ascending = ["Average", "Conf."], [False, True]
    frame = frame.sort_values(order, ascending=ascending, na_position="last")
    frame.insert(0, "Rank", range(1, len(frame) + 1))
    runs_of = [row[~np.isnan(row)] for row in frame[runs].to_numpy(dtype=float)]
    frame["IQM"] = [intervals.iqm(r) for r in runs_of]
    frame["CI low"], frame["CI high"] = zip(*(intervals.interval(r) for r in runs_of),
                                            strict=True)  # fmt: skip
    solved = [intervals.solved_rate(r, threshold) for r in runs_of]
    frame["Solved rate"], frame["Solved low"], frame["Solved high"] = zip(*solved, strict=True)
    leader = runs_of[0]
    frame["P(1st better)"] = [math.nan] + [
        intervals.probability_of_improvement(leader, r) for r in runs_of[1:]
    ]
    confidence = race.confidence if race is not None else intervals.CONFIDENCE
    frame["vs 1st"] = ["leader"] + [_versus(leader, r, confidence) for r in runs_of[1:]]
    extra: list[str] = []
    if race is not None:
        frame["Race"] = [racing.status(c, now) for c in frame["Conf."]]
        extra += RACE_COLUMNS
    if space.leaderboard_confirm:
        confirmed = racing.confirmation_scores(rerun_trials)
        got = [confirmed.get(c, np.array([])) for c in frame["Conf."]]
        frame["Confirm"] = [float(g.mean()) if g.size else math.nan for g in got]
        frame["Confirm runs"] = [int(g.size) for g in got]
        frame["Confirm CI low"], frame["Confirm CI high"] = zip(
            *(intervals.interval(g) for g in got), strict=True)  # fmt: skip
        extra += CONFIRM_COLUMNS
    if space.objectives:
        extra += _objective_means(frame, space)
    columns = [
        "Rank",
        "Conf.",
        "Search trial",
        *param_names(space),
        "Search",
        *runs,
        "Runs",
        "Average",
        "Std",
        *INTERVAL_COLUMNS,
        *extra,
    ]
    return frame[columns].reset_index(drop=True)


OBJECTIVE_RUNS = "objective runs"  # a row's runs' objective vectors, while it is built


def _objective_means(frame: pd.DataFrame, space: Space) -> list[str]:
    """A multi-objective search's leaderboard: each objective's mean over a row's runs
    that measured it. steps_to_threshold's is over those that reached the threshold,
    so ``steps_to_threshold reached`` beside it says how many of the row's runs did
    (a mean of 1 run of 5 reads otherwise like one of 5)."""
    rows = list(frame[OBJECTIVE_RUNS]) if OBJECTIVE_RUNS in frame else [None] * len(frame)
    columns = []
    for k, (name, _) in enumerate(space.objectives):
        means, counts = [], []
        for vectors in rows:
            got = [v[k] for v in (vectors if isinstance(vectors, list) else [])
                   if v and v[k] is not None]  # fmt: skip
            means.append(float(np.mean(got)) if got else math.nan)
            counts.append(len(got))
        frame[f"{name} mean"] = means
        columns.append(f"{name} mean")
        if name == "steps_to_threshold":
            frame[f"{name} reached"] = counts
            columns.append(f"{name} reached")
    return columns


# What each leaderboard row says of its runs beyond Average and Std
# (sweeper.results.intervals): the IQM, the mean's 95% interval, the solved
# rate with its interval, and how the row stands against rank 1.
INTERVAL_COLUMNS = ("IQM", "CI low", "CI high", "Solved", "Solved rate", "Solved low",
                    "Solved high", "P(1st better)", "vs 1st")  # fmt: skip


# A race's rows: where each configuration ended (racing.status).
RACE_COLUMNS = ("Race",)
# A confirmed leaderboard's: the mean of the confirmation runs (fresh seeds, after
# the ranking chose), how many, and its interval.
CONFIRM_COLUMNS = ("Confirm", "Confirm runs", "Confirm CI low", "Confirm CI high")


def _versus(leader: np.ndarray, runs: np.ndarray, confidence: float) -> str:
    """``behind``: rank 1 is separated from this row at ``confidence``; ``tied``: it
    is not; ``-``: either has fewer than two runs, too few to tell."""
    apart = intervals.separated(leader, runs, confidence)
    return "-" if apart is None else "behind" if apart else "tied"


def _row_start(
    rank: int, trial: FrozenTrial, source: FrozenTrial | None, space: Space
) -> dict[str, Any]:
    """A row's first cells: what it re-runs, and its search score (as the re-runs
    were queued with them; a sweep queued before they were, from its source)."""
    attrs = trial.user_attrs
    row: dict[str, Any] = {"Conf.": rank}
    if "search_label" in attrs:
        row["Search trial"], row["Search"] = attrs["search_label"], attrs["search_score"]
    elif source is not None:
        row["Search trial"] = source.user_attrs.get("label", f"trial {source.number}")
        row["Search"] = source.value
    else:
        row["Search trial"], row["Search"] = f"trial {attrs['source_trial']}", np.nan
    row.update({name: trial.params.get(name) for name in param_names(space)})
    return row


def seed_scores(trial: FrozenTrial) -> str:
    """A trial of several seeds: each seed's objective, in seed order ("-": none)."""
    seeds = trial.user_attrs.get("seeds") or []
    return ", ".join("-" if s.get("objective") is None else f"{s['objective']:.2f}"
                     for s in seeds)  # fmt: skip


def search_table(search_trials: list[FrozenTrial], space: Space, top: int) -> pd.DataFrame:
    """The best search trials, for before the re-runs exist: each one's score (its
    objective; of several seeds, their ``seed_score``, each seed's beside it) beside
    the last and the best 100-episode moving average of its training returns."""
    rows = []
    for trial in sorted(completed(search_trials), key=lambda t: (-t.value, t.number))[:top]:
        row: dict[str, Any] = {
            "Trial": trial.user_attrs.get("label", str(trial.number)),
            "#": trial.number,
        }
        # a PBT population has no params of its own: its best member's at the end
        params = trial.params or trial.user_attrs.get("best_member_params", {})
        row.update({name: params.get(name) for name in param_names(space)})
        row["Score"] = trial.value
        if space.seeds_per_trial > 1:  # its seeds' own, of which Score is the seed_score
            row["Seed scores"] = seed_scores(trial)
        row.update(objective_cells(trial, space))  # a multi-objective search's
        # the training curve's 100-episode moving average at its end and at its best
        # (train_best100: recorded since issue 34), beside the objective
        row["Train last 100"] = trial.user_attrs.get("train_last100")
        row["Train best 100"] = trial.user_attrs.get("train_best100")
        row["Steps"] = trial.user_attrs.get("steps")
        row["Seconds"] = trial.user_attrs.get("wall_time_s")
        rows.append(row)
    frame = pd.DataFrame(rows)
    if not frame.empty:
        frame.insert(0, "Rank", range(1, len(frame) + 1))
    return frame


def objective_cells(trial: FrozenTrial, space: Space) -> dict[str, Any]:
    """A trial's objectives as a table shows them: "never" for a threshold not reached,
    "-" for what was not measured (a pruned trial's); {} unless the search has
    several objectives."""
    measured = pareto.vector(trial)
    values = measured or [None] * len(space.objectives)
    return {name: value if value is not None else
            "never" if name == "steps_to_threshold" and measured else "-"
            for (name, _), value in zip(space.objectives, values, strict=True)}  # fmt: skip


def pareto_table(search_trials: list[FrozenTrial], space: Space) -> pd.DataFrame:
    """A multi-objective search's Pareto front: each completed trial no other beats on
    every objective, with its objectives as measured ("never": the threshold was not
    reached) and its score, in the first objective's order."""
    first, direction = space.objectives[0]
    on_front = pareto.front(completed(search_trials), space.objectives)
    rows = []
    for trial in on_front:
        params = trial.params
        row: dict[str, Any] = {"Trial": trial.user_attrs.get("label", str(trial.number)),
                               "#": trial.number}  # fmt: skip
        row.update({name: params.get(name) for name in param_names(space)})
        row.update(objective_cells(trial, space))
        row["Score"] = trial.value
        rows.append(row)
    sign = -1 if direction == "maximize" else 1

    def order(row: dict[str, Any]) -> tuple[float, int]:
        value = row[first]
        return (math.inf if isinstance(value, str) else sign * value, row["#"])

    return pd.DataFrame(sorted(rows, key=order))
