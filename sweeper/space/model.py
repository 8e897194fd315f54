"""A validated space, as the rest of the sweeper uses it: two kinds, one base.

``SearchSpace`` searches one agent's hyperparameters; ``ComparisonSpace`` puts
agents side by side, one grid point each. Both are a ``Space``: what a sweep
needs of either (the searched parameters, a trial's setup, labels, re-runs,
the resolved form that ``sweeper plan`` prints and a sweep records).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import pairwise
from typing import Any

import optuna

from agents import Budget, EnvSpec
from agents.pbt import PBTPlan


@dataclass(frozen=True)
class Param:
    """One searched hyperparameter: a list of choices, or an int/float range."""

    name: str
    choices: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    log: bool = False
    step: float | None = None
    integer: bool = False

    def suggest(self, trial: optuna.Trial) -> Any:
        if self.choices:
            return trial.suggest_categorical(self.name, list(self.choices))
        if self.integer:
            return trial.suggest_int(
                self.name, int(self.low), int(self.high), step=int(self.step or 1), log=self.log
            )
        return trial.suggest_float(self.name, self.low, self.high, step=self.step, log=self.log)

    def outside(self, value: Any) -> str | None:
        """Why ``value`` is not one this parameter can take, or None."""
        if self.choices:
            if value not in self.choices:
                return f"expected one of its choices {list(self.choices)}, got {value!r}"
            return None
        if not self.low <= value <= self.high:
            return f"expected a value in its range [{self.low:g}, {self.high:g}], got {value!r}"
        return None

    def to_dict(self) -> dict[str, Any]:
        if self.choices:
            return {"choices": list(self.choices)}
        out: dict[str, Any] = {"low": self.low, "high": self.high, "log": self.log}
        if self.step is not None:
            out["step"] = self.step
        return out


@dataclass(frozen=True)
class Pruner:
    """How a sweep stops trials early: an Optuna pruner by name, its settings in env
    steps (``sweeper.space.schema.PRUNER_SETTINGS``), and the greedy evaluations,
    on ``eval_episodes`` shared episodes, that it compares trials on.

    Trials are evaluated at its *checkpoints*: the rungs of successive halving
    (``min_resource x reduction_factor^k``, from the rung its
    ``min_early_stopping_rate`` starts at), every rung of every Hyperband
    bracket (the same geometric ladder, from rung 0), every ``interval_steps``
    for the median pruner; each below the trial's budget, which ends it anyway.
    """

    name: str = "none"
    settings: Mapping[str, int] = field(default_factory=dict)
    eval_episodes: int = 10

    @property
    def active(self) -> bool:
        return self.name != "none"

    def checkpoints(self, max_steps: int) -> tuple[int, ...]:
        """The env steps at which a trial of ``max_steps`` is evaluated."""
        s = self.settings
        if self.name == "median":
            return tuple(range(s["interval_steps"], max_steps, s["interval_steps"]))
        if self.name in ("successive_halving", "hyperband"):
            top = min(max_steps, s.get("max_resource") or max_steps)
            rung = s.get("min_early_stopping_rate", 0)
            steps = []
            while s["min_resource"] * s["reduction_factor"] ** rung < top:
                steps.append(s["min_resource"] * s["reduction_factor"] ** rung)
                rung += 1
            return tuple(steps)
        return ()

    def expected_steps(self, max_steps: int) -> float | None:
        """The env steps a trial spends on average if, at each checkpoint, one in
        ``reduction_factor`` goes on (successive halving's rule; for Hyperband the
        rule of its most aggressive bracket); None for the median pruner, which
        stops no set share. What the progress display's ETA counts in."""
        if self.name not in ("successive_halving", "hyperband"):
            return None
        ladder = (0, *self.checkpoints(max_steps), max_steps)
        factor = self.settings["reduction_factor"]
        return sum((b - a) / factor**k for k, (a, b) in enumerate(pairwise(ladder)))

    def to_dict(self) -> str | dict[str, Any]:
        if not self.active:
            return self.name
        return {"name": self.name, **self.settings, "eval_episodes": self.eval_episodes}


@dataclass(frozen=True)
class PBT:
    """Population-based training's settings (``sampler: pbt``): each trial of the
    search is a population of ``population`` members trained under ``plan``
    (``agents.pbt``; its seed is set per population, ``Phase.pbt_population``)."""

    population: int
    plan: PBTPlan

    @property
    def mutate(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.plan.mutables)

    def to_dict(self) -> dict[str, Any]:
        plan = self.plan
        return {"population": self.population, "interval": plan.interval,
                "quantile": plan.quantile, "resample_probability": plan.resample_probability,
                "perturb": list(plan.factors), "mutate": list(self.mutate),
                "eval_episodes": plan.eval_episodes, "replay": plan.replay}  # fmt: skip


@dataclass(frozen=True)
class Race:
    """Racing re-runs (``leaderboard.race``, ``sweeper.results.racing``): after the
    first seeds, rounds of ``round`` more seeds go only to the configurations not
    yet separated from the leader at ``confidence``, up to ``max_seeds`` each."""

    max_seeds: int
    confidence: float = 0.95
    round: int = 5

    def to_dict(self) -> dict[str, Any]:
        return {"max_seeds": self.max_seeds, "confidence": self.confidence, "round": self.round}


@dataclass(frozen=True)
class Arm:
    """One agent of a comparison, at its own settings and budget."""

    fixed: dict[str, Any]
    budget: Budget

    def to_dict(self) -> dict[str, Any]:
        return {"fixed": dict(self.fixed), "budget": self.budget.to_dict()}


@dataclass(frozen=True, kw_only=True)
class Space:
    """What every validated space has. ``trials`` is the planned number of search trials."""

    name: str
    source_file: str
    env: EnvSpec
    sampler: str
    trials: int
    seed: int
    objective: str = "eval"
    eval_episodes: int = 100
    pruner: Pruner = Pruner()
    leaderboard_top: int = 10
    leaderboard_seeds: int = 5
    # fresh seeds for the leader and whatever is tied with it, after the ranking
    leaderboard_confirm: int = 0
    leaderboard_race: Race | None = None
    pbt: PBT | None = None  # population-based training (a search's sampler: pbt)
    # a search's grid of these configurations alone (``points:``): slot k trains points[k]
    points: tuple[dict[str, Any], ...] = ()
    # warm starts (``enqueue:``): slot k trains enqueue[k] (the sampler draws what it omits)
    enqueue: tuple[dict[str, Any], ...] = ()
    # each search trial's seeds, trained side by side and scored together by
    # seed_score ("mean" or "iqm"); a search's only, a comparison's is 1
    seeds_per_trial: int = 1
    seed_score: str = "mean"
    # the sampler's settings given (``SAMPLER_SETTINGS``; the others Optuna's defaults)
    sampler_settings: Mapping[str, Any] = field(default_factory=dict)
    # a multi-objective search (``objectives:``): (measure, direction) pairs, in order
    objectives: tuple[tuple[str, str], ...] = ()
    # seconds each `sweeper run` of it claims new trials for (``time_limit:``); a
    # setting of its runs, not part of what the sweep is: never in ``to_dict``, so
    # a resumed sweep may change it
    time_limit: float | None = None
    description: str = ""
    source: str = ""

    @property
    def searched(self) -> tuple[Param, ...]:
        raise NotImplementedError

    @property
    def agents(self) -> tuple[str, ...]:
        raise NotImplementedError

    @property
    def hyperparameters(self) -> tuple[Param, ...]:
        """The searched hyperparameters of the agent, the columns of its tables (a
        comparison has none: its rows differ by agent, named by their label)."""
        return ()

    def setup(self, params: Mapping[str, Any]) -> tuple[str, dict[str, Any], Budget]:
        """(agent, config values, budget) of a trial with these searched values."""
        raise NotImplementedError

    def label(self, number: int, params: Mapping[str, Any] | None = None) -> str:
        """How a trial is named in reports."""
        return f"trial {number}"

    def suggest(self, trial: optuna.Trial) -> dict[str, Any]:
        """Ask the trial for a value of every searched parameter."""
        return {p.name: p.suggest(trial) for p in self.searched}

    def grid(self) -> dict[str, list[Any]]:
        return {p.name: list(p.choices) for p in self.searched}

    @property
    def reruns(self) -> int:
        """The re-runs of the first round: every top configuration's first seeds."""
        return self.leaderboard_top * self.leaderboard_seeds

    @property
    def ranking_seeds(self) -> int:
        """The most seeds a configuration gets for its ranking: ``max_seeds`` of a
        race, else ``seeds``. Confirmation runs are numbered after them."""
        race = self.leaderboard_race
        return race.max_seeds if race else self.leaderboard_seeds

    @property
    def max_reruns(self) -> int:
        """The most re-runs the leaderboard can take: a race run to ``max_seeds`` for
        every configuration, and every one of them confirmed."""
        return self.leaderboard_top * (self.ranking_seeds + self.leaderboard_confirm)

    def reruns_text(self) -> str:
        """The leaderboard's re-runs, in words: ``sweeper plan`` and ``sweeper create``."""
        text = f"{self.reruns} (top {self.leaderboard_top} x {self.leaderboard_seeds} seeds)"
        race = self.leaderboard_race
        if race is not None:
            text += (f", then rounds of {race.round} more for those not separated from the "
                     f"leader at {race.confidence:.0%}, up to {race.max_seeds} each")  # fmt: skip
        if self.leaderboard_confirm:
            text += (f", then {self.leaderboard_confirm} confirmation seeds for the leader and "
                     "whatever is tied with it")  # fmt: skip
        if race is not None or self.leaderboard_confirm:
            text += f": at most {self.max_reruns}"
        return text

    @property
    def solved_threshold(self) -> float | None:
        """The return that counts as solved (``EnvSpec.solved_threshold``)."""
        return self.env.solved_threshold

    def to_dict(self) -> dict[str, Any]:
        """The resolved space: what ``sweeper plan`` prints and a sweep records."""
        raise NotImplementedError

    def _head(self) -> dict[str, Any]:
        # a sampler without settings by its name alone: sweeps recorded before stay equal
        sampler = ({"name": self.sampler, **self.sampler_settings} if self.sampler_settings
                   else self.sampler)  # fmt: skip
        return {"name": self.name, "env": self.env.to_dict(), "sampler": sampler,
                "trials": self.trials, "seed": self.seed}  # fmt: skip

    def _tail(self) -> dict[str, Any]:
        return {"objective": self.objective, "eval_episodes": self.eval_episodes,
                "pruner": self.pruner.to_dict()}  # fmt: skip

    def _leaderboard(self) -> dict[str, Any]:
        board: dict[str, Any] = {"top": self.leaderboard_top, "seeds": self.leaderboard_seeds}
        if self.leaderboard_confirm:  # only when set: sweeps recorded before stay equal
            board["confirm"] = self.leaderboard_confirm
        if self.leaderboard_race:
            board["race"] = self.leaderboard_race.to_dict()
        return {"leaderboard": board}


@dataclass(frozen=True, kw_only=True)
class SearchSpace(Space):
    """A search over one agent's hyperparameters."""

    agent: str
    budget: Budget
    fixed: dict[str, Any] = field(default_factory=dict)
    params: tuple[Param, ...] = ()
    trials_per_experiment: int | None = None

    @property
    def searched(self) -> tuple[Param, ...]:
        return self.params

    @property
    def hyperparameters(self) -> tuple[Param, ...]:
        return self.params

    @property
    def agents(self) -> tuple[str, ...]:
        return (self.agent,)

    def setup(self, params: Mapping[str, Any]) -> tuple[str, dict[str, Any], Budget]:
        return self.agent, {**self.fixed, **params}, self.budget

    def label(self, number: int, params: Mapping[str, Any] | None = None) -> str:
        """Gülsøy counted 'experiment 13, trial 10'; a PBT trial is a population."""
        if self.pbt:
            return f"population {number}"
        if self.trials_per_experiment:
            experiment, trial = divmod(number, self.trials_per_experiment)
            return f"exp {experiment + 1} trial {trial + 1}"
        return super().label(number, params)

    def to_dict(self) -> dict[str, Any]:
        head = self._head()
        out = {"name": head.pop("name"), "agent": self.agent, **head,
               "budget": self.budget.to_dict(), **self._tail(), "fixed": dict(self.fixed),
               "params": {p.name: p.to_dict() for p in self.params},
               **self._leaderboard()}  # fmt: skip
        if self.trials_per_experiment:
            out["experiments"] = self.trials // self.trials_per_experiment
            out["trials_per_experiment"] = self.trials_per_experiment
        if self.pbt:
            out["pbt"] = self.pbt.to_dict()
        if self.points:
            out["points"] = [dict(point) for point in self.points]
            del out["params"]
        if self.enqueue:  # only when set, as below
            out["enqueue"] = [dict(point) for point in self.enqueue]
        if self.seeds_per_trial > 1:  # only when set: sweeps recorded before stay equal
            out["seeds_per_trial"] = self.seeds_per_trial
            out["seed_score"] = self.seed_score
        if self.objectives:  # only when set, as above
            out["objectives"] = dict(self.objectives)
        return out


@dataclass(frozen=True, kw_only=True)
class ComparisonSpace(Space):
    """Agents side by side, each at its own settings and budget: one trial per agent."""

    arms: dict[str, Arm]

    @property
    def searched(self) -> tuple[Param, ...]:
        return (Param("agent", choices=tuple(self.arms)),)

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(self.arms)

    def setup(self, params: Mapping[str, Any]) -> tuple[str, dict[str, Any], Budget]:
        arm = self.arms[params["agent"]]
        return params["agent"], dict(arm.fixed), arm.budget

    def label(self, number: int, params: Mapping[str, Any] | None = None) -> str:
        return str(params["agent"]) if params else super().label(number, params)

    def to_dict(self) -> dict[str, Any]:
        return {**self._head(), **self._tail(), **self._leaderboard(),
                "agents": {name: arm.to_dict() for name, arm in self.arms.items()}}  # fmt: skip
