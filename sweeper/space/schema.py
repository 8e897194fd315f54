"""The shape of a space file: one pydantic model per kind of space, every bound once.

A space is a search (``agent:``, ``params:``) or a comparison of agents
(``agents:``): a discriminated union of ``SearchDocument`` and
``ComparisonDocument``, told apart by the ``agents`` key. What depends on the
agent (which hyperparameters exist, their types, what the agent accepts) is
checked after this, in ``sweeper.space``, through the same layer
(``agents.validation``).

The bounds of counts live here and nowhere else; the command line uses the
same types (``Workers``, ``EvalEpisodes``, ``Seed``...). An Optuna study holds
every trial in memory (and every worker loads them all to claim one), so a
sweep has at most ``MAX_TRIALS`` search trials; the re-runs are a study too, so
``MAX_LEADERBOARD_TOP`` x ``MAX_LEADERBOARD_SEEDS`` stays within it. Evaluation
episodes are played in full and kept per trial; 10,000 is 100 times the usual.
"""

from __future__ import annotations

import math
import os
import re
from typing import Annotated, Any, ClassVar, Literal

from pydantic import AfterValidator, BeforeValidator, Discriminator, Field, Tag, model_validator

from agents import Budget, EnvSpec, get_agent
from agents.pbt import PBTPlan, copiers
from agents.validation import (
    Bool,
    ConfigError,
    Document,
    Integer,
    Number,
    Positive,
    Text,
    bounded,
    show,
)
from sweeper.space.seeding import MAX_SEED

MAX_TRIALS = 100_000
MAX_LEADERBOARD_TOP = 1_000
MAX_LEADERBOARD_SEEDS = 100
MAX_SEEDS_PER_TRIAL = 100  # a search trial's seeds, trained side by side (and the memory check)
MAX_EVAL_EPISODES = 10_000
# Local worker processes: each is one core's work, and beyond a few per core
# they only compete (and each loads torch: about 300 MB).
MAX_WORKERS = 4 * (os.cpu_count() or 1)
# What `sweeper run` starts without --workers: two, where there are two cores.
DEFAULT_WORKERS = max(1, min(2, os.cpu_count() or 1))

SAMPLERS = ("random", "grid", "tpe", "cmaes", "gp", "qmc", "nsga2", "pbt")
# Each sampler's settings (Optuna's own samplers' arguments, sweeper.results.study);
# none has a required one. cmaes and qmc draw numbers only (``NUMERIC_SAMPLERS``).
SAMPLER_SETTINGS: dict[str, tuple[str, ...]] = {
    "random": (), "grid": (), "pbt": (),
    "tpe": ("n_startup_trials",),
    "cmaes": ("n_startup_trials", "popsize"),
    "gp": ("n_startup_trials", "deterministic_objective"),
    "qmc": ("qmc_type", "scramble"),
    "nsga2": ("population_size", "mutation_prob", "crossover_prob", "swapping_prob"),
}  # fmt: skip
NUMERIC_SAMPLERS = ("cmaes", "qmc")
# Hyperparameters that fix what a member's state is (its networks' shape, its
# replay memory's size): population-based training copies states between
# members, so it never mutates these.
PBT_FIXED_KEYS = ("hidden_size", "layers", "hidden_sizes", "buffer_size")
# Carried, not mutated, unless ``pbt.mutate`` names them (a copy takes its
# source's: ``PBTPlan.carried``): a value-based member's networks
# estimate returns discounted by its own gamma, so a copy whose gamma moved
# starts from values of another objective (measured on pbt_dqn: README
# "Population-based training").
PBT_CARRIED_KEYS = ("gamma",)
MAX_PBT_FACTORS = 16
# Each pruner's settings and their defaults (None: required), all counted in env
# steps; they are Optuna's own pruners' arguments (``sweeper.results.study``),
# plus how often the median pruner evaluates. Every pruner but none compares
# trials on greedy evaluations of ``eval_episodes`` shared episodes.
PRUNER_SETTINGS: dict[str, dict[str, int | None]] = {
    "none": {},
    "median": {"n_startup_trials": 5, "n_warmup_steps": 0, "interval_steps": 50_000,
               "n_min_trials": 1},
    "successive_halving": {"min_resource": None, "reduction_factor": 4,
                           "min_early_stopping_rate": 0, "bootstrap_count": 0},
    "hyperband": {"min_resource": None, "max_resource": None, "reduction_factor": 3,
                  "bootstrap_count": 0},
}  # fmt: skip
PRUNERS = tuple(PRUNER_SETTINGS)
DEFAULT_CHECKPOINT_EPISODES = 10
OBJECTIVES = ("eval", "train_last100", "train_best100")
# What a trial measures that a multi-objective search (``objectives:``) may trade
# off (``sweeper.run.trial.measures``): the three objectives above; train_mean, the
# mean return over every training episode (the area under the learning curve, per
# episode); steps_to_threshold, the env steps at which the 100-episode moving
# average of training returns first reached the env's solved threshold; seed_std,
# the standard deviation of a trial's seeds' scores (seeds_per_trial >= 2); and
# wall_time_s, the trial's seconds (shared with its neighbours when trained side
# by side).
MEASURES = (*OBJECTIVES, "train_mean", "steps_to_threshold", "seed_std", "wall_time_s")
DIRECTIONS = ("maximize", "minimize")
# Samplers that draw for a multi-objective search: NSGA-II and TPE search the front,
# random, grid and QMC draw as they always do; CMA-ES and GP model one score.
MULTI_OBJECTIVE_SAMPLERS = ("nsga2", "tpe", "random", "grid", "qmc")
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
# A sweep's name is a folder (at most 255 bytes on most file systems) and a
# study (with ":reruns" after it for the re-runs).
MAX_NAME = 100


def is_sweep_name(name: str) -> bool:
    """Whether ``name`` can name a sweep: its folder, its studies."""
    return len(name) <= MAX_NAME and NAME_PATTERN.fullmatch(name) is not None


def _check_name(name: str) -> str:
    if not is_sweep_name(name):
        raise ConfigError("", f"expected letters, digits, '_', '-' or '.' (at most {MAX_NAME}), "
                          f"not starting with '.' or '-', got {show(name)}")  # fmt: skip
    return name


# A sweep's name is a folder of the results and a study of the storage.
SweepName = Annotated[Text, AfterValidator(_check_name)]
Seed = bounded(0, MAX_SEED)
Trials = bounded(1, MAX_TRIALS)
EvalEpisodes = bounded(1, MAX_EVAL_EPISODES)
Workers = bounded(1, MAX_WORKERS)
SideBySide = bounded(1, MAX_TRIALS)  # trials one worker trains side by side

# How long one `sweeper run` (or `sweeper worker`) may claim trials: a number of
# seconds, or hours, minutes and seconds as 2h, 90m, 1h30m, 45s; at most a year.
MAX_TIME_LIMIT_S = 366 * 24 * 3600
_DURATION = re.compile(r"(?:(\d+(?:\.\d*)?)h)?(?:(\d+(?:\.\d*)?)m)?(?:(\d+(?:\.\d*)?)s)?")


def _seconds(value: Any) -> Any:
    """A duration as its seconds: 7200, "7200", "2h", "1h30m", "90m", "45s"."""
    if isinstance(value, str):
        text = value.strip()
        match = _DURATION.fullmatch(text)
        if text and match is not None and any(match.groups()):
            hours, minutes, seconds = (float(part or 0) for part in match.groups())
            return hours * 3600 + minutes * 60 + seconds
    number = _as_duration_number(value)
    if number is None:
        raise ConfigError("", f"expected a duration such as 2h, 90m, 1h30m or 45s (or a "
                          f"number of seconds), got {show(value)}")  # fmt: skip
    return number


def _as_duration_number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        return None
    return number if math.isfinite(number) else None


def _within_a_year(seconds: float) -> float:
    if not 0 < seconds <= MAX_TIME_LIMIT_S:
        raise ConfigError("", f"expected a duration above 0 and at most {MAX_TIME_LIMIT_S // 86400}"
                          f" days, got {seconds:g} s")  # fmt: skip
    return seconds


TimeLimit = Annotated[float, BeforeValidator(_seconds), AfterValidator(_within_a_year)]


class BudgetDocument(Document):
    """How long one trial trains (``agents.Budget``)."""

    expected: ClassVar[str] = "max_steps and/or max_episodes"
    max_steps: Positive | None = None
    max_episodes: Positive | None = None
    stop_above: Number | None = None
    stop_below: Number | None = None
    window: Positive = 100

    @model_validator(mode="after")
    def _limits(self) -> BudgetDocument:
        if self.max_steps is None and self.max_episodes is None:
            raise ConfigError("", f"expected {self.expected}")
        above, below = self.stop_above, self.stop_below
        if above is not None and below is not None and below >= above:
            raise ConfigError("stop_below", f"must be below stop_above ({above}), got {below}")
        return self

    def budget(self) -> Budget:
        return Budget(self.max_steps, self.max_episodes, self.stop_above, self.stop_below,
                      self.window)  # fmt: skip


class EnvDocument(Document):
    """Which Gymnasium env, with which keyword arguments (``env: ID`` for none)."""

    expected: ClassVar[str] = "an env id and its kwargs"
    id: Text = EnvSpec().id  # or Gymnasium's module:EnvId
    kwargs: dict[Text, Any] = Field(default_factory=dict)
    package: Text | None = None  # a module that registers the env, imported first
    solved: Number | None = None  # the return that counts as solved, if not the env's own


def _env_shorthand(value: Any) -> Any:
    return {"id": value} if isinstance(value, str) else value


def _confidence(value: float) -> float:
    if not 0.5 <= value < 1:
        raise ConfigError("", f"expected a confidence in [0.5, 1), got {show(value)}")
    return value


class RaceDocument(Document):
    """Racing re-runs: rounds of ``round`` more seeds (default: ``leaderboard.seeds``)
    for the configurations not yet separated from the leader at ``confidence``."""

    max_seeds: bounded(2, MAX_LEADERBOARD_SEEDS)
    confidence: Annotated[Number, AfterValidator(_confidence)] = 0.95
    round: bounded(1, MAX_LEADERBOARD_SEEDS) | None = None


class LeaderboardDocument(Document):
    """How many of the best configurations are re-run, over how many seeds; how many
    fresh seeds confirm the winner; and whether the seeds race."""

    top: bounded(0, MAX_LEADERBOARD_TOP) | None = None  # default: 10, or every agent compared
    seeds: bounded(1, MAX_LEADERBOARD_SEEDS) = 5
    confirm: bounded(0, MAX_LEADERBOARD_SEEDS) = 0
    race: RaceDocument | None = None

    @model_validator(mode="after")
    def _race_goes_past_the_first_seeds(self) -> LeaderboardDocument:
        if self.race is not None and self.race.max_seeds <= self.seeds:
            raise ConfigError("race.max_seeds",
                              f"expected more than leaderboard.seeds ({self.seeds}), "
                              f"got {self.race.max_seeds}")  # fmt: skip
        ranking = self.seeds if self.race is None else self.race.max_seeds
        if ranking + self.confirm > MAX_LEADERBOARD_SEEDS:
            raise ConfigError("confirm", f"the ranking's seeds ({ranking}) and "
                              f"confirm together must be at most {MAX_LEADERBOARD_SEEDS}, got "
                              f"{ranking + self.confirm}")  # fmt: skip
        return self


class ChoicesDocument(Document):
    """A searched parameter's choices (``lr: [1e-3, 1e-4]`` is short for this)."""

    choices: Annotated[list[Any], Field(min_length=1)]


class RangeDocument(Document):
    """A searched float parameter's range."""

    low: Number
    high: Number
    log: Bool = False
    step: Number | None = None

    @model_validator(mode="after")
    def _consistent(self) -> RangeDocument:
        if self.low > self.high:
            raise ConfigError("", f"low ({self.low}) must not exceed high ({self.high})")
        if self.log and self.low <= 0:
            raise ConfigError("low", f"a log-scale range needs low > 0, got {self.low}")
        if self.step is not None and self.step <= 0:
            raise ConfigError("step", f"expected a positive step, got {self.step}")
        if self.step is not None and self.log:
            raise ConfigError("step", "step cannot be combined with log: true")
        return self


class IntRangeDocument(RangeDocument):
    """A searched integer parameter's range."""

    low: Integer
    high: Integer
    step: Integer | None = None


def _fraction(low_open: bool, high: float):
    def check(value: float) -> float:
        low_ok = value > 0 if low_open else value >= 0
        if not (low_ok and value <= high):
            bound = "(0" if low_open else "[0"
            raise ConfigError("", f"expected a number in {bound}, {high}], got {show(value)}")
        return value

    return Annotated[Number, AfterValidator(check)]


def _factor(value: float) -> float:
    if not 0 < value < 1e6:
        raise ConfigError("", f"expected a positive factor below 1e6, got {show(value)}")
    return value


class PBTDocument(Document):
    """Population-based training's settings (``sampler: pbt``), all in env steps
    and members: ``agents.pbt`` says what each does."""

    population: bounded(2, MAX_TRIALS) = 32
    interval: Positive
    quantile: _fraction(True, 0.5) = PBTPlan.quantile
    resample_probability: _fraction(False, 1.0) = PBTPlan.resample_probability
    perturb: Annotated[list[Annotated[Number, AfterValidator(_factor)]],
                       Field(min_length=1, max_length=MAX_PBT_FACTORS)] = Field(
        default_factory=lambda: list(PBTPlan.factors))  # fmt: skip
    mutate: Annotated[list[Text], Field(min_length=1)] | None = None  # default: all it may
    eval_episodes: EvalEpisodes = PBTPlan.eval_episodes
    replay: Literal["copy", "keep"] = PBTPlan.replay

    @model_validator(mode="after")
    def _someone_copies(self) -> PBTDocument:
        """At least one member copies each round (``agents.pbt.copiers``): the
        error names the setting given, population unless quantile was. Members
        of different network shapes never copy each other, so a searched shape
        splits the population further; that is drawn, and is not checked here."""
        size, quantile = self.population, self.quantile
        if copiers(size, quantile):
            return self
        members = math.ceil(1 / quantile)
        members += copiers(members, quantile) == 0  # where floats round it below 1
        key = "quantile" if "quantile" in self.model_fields_set else "population"
        raise ConfigError(key, f"{size} members at quantile {quantile}: floor({size} x "
                          f"{quantile}) = 0 of them would ever copy another; expected "
                          f"at least {members} members, or a quantile of at least "
                          f"1/{size}")  # fmt: skip


class SamplerDocument(Document):
    """A sampler and its settings (``sampler: gp`` is short for ``{name: gp}``);
    which settings a sampler takes is ``SAMPLER_SETTINGS``, their defaults Optuna's."""

    expected: ClassVar[str] = "a sampler name, or a mapping with its name and settings"
    name: Literal[SAMPLERS]
    n_startup_trials: bounded(0, MAX_TRIALS) | None = None
    popsize: bounded(2, MAX_TRIALS) | None = None
    deterministic_objective: Bool | None = None
    qmc_type: Literal["sobol", "halton"] | None = None
    scramble: Bool | None = None
    population_size: bounded(2, MAX_TRIALS) | None = None
    mutation_prob: _fraction(False, 1.0) | None = None
    crossover_prob: _fraction(False, 1.0) | None = None
    swapping_prob: _fraction(False, 1.0) | None = None

    @model_validator(mode="after")
    def _settings_of_its_sampler(self) -> SamplerDocument:
        own = SAMPLER_SETTINGS[self.name]
        for key in SamplerDocument.model_fields.keys() - {"name"}:
            if getattr(self, key) is not None and key not in own:
                known = ", ".join(own) or "none"
                raise ConfigError(key, f"not a setting of the {self.name} sampler; "
                                  f"its settings: {known}")  # fmt: skip
        return self

    @property
    def settings(self) -> dict[str, Any]:
        """The settings given (the others are Optuna's defaults)."""
        return {key: getattr(self, key) for key in SAMPLER_SETTINGS[self.name]
                if getattr(self, key) is not None}  # fmt: skip


def _sampler_shorthand(value: Any) -> Any:
    return {"name": value} if isinstance(value, str) else value


SamplerField = Annotated[SamplerDocument, BeforeValidator(_sampler_shorthand)]


class PrunerDocument(Document):
    """A pruner and its settings (``pruner: median`` is short for ``{name: median}``);
    which settings a pruner takes, and their defaults, are ``PRUNER_SETTINGS``."""

    expected: ClassVar[str] = "a pruner name, or a mapping with its name and settings"
    name: Literal[PRUNERS]
    eval_episodes: EvalEpisodes = DEFAULT_CHECKPOINT_EPISODES
    min_resource: Positive | None = None
    max_resource: Positive | None = None
    reduction_factor: bounded(2, 1000) | None = None
    min_early_stopping_rate: bounded(0, 100) | None = None
    bootstrap_count: bounded(0, MAX_TRIALS) | None = None
    n_startup_trials: bounded(0, MAX_TRIALS) | None = None
    n_warmup_steps: bounded(0, 10**12) | None = None
    interval_steps: Positive | None = None
    n_min_trials: bounded(1, MAX_TRIALS) | None = None

    @model_validator(mode="after")
    def _settings_of_its_pruner(self) -> PrunerDocument:
        own = PRUNER_SETTINGS[self.name]
        for key in PrunerDocument.model_fields.keys() - {"name", "eval_episodes"}:
            if getattr(self, key) is not None and key not in own:
                known = ", ".join(["eval_episodes", *own]) if own else "none"
                raise ConfigError(key, f"not a setting of the {self.name} pruner; "
                                  f"its settings: {known}")  # fmt: skip
        for key, default in own.items():
            if default is None and getattr(self, key) is None and key != "max_resource":
                raise ConfigError(key, f"missing; the {self.name} pruner needs it (in env steps)")
        return self

    @property
    def settings(self) -> dict[str, int | None]:
        """Its pruner's settings, given or default (max_resource None: the budget's)."""
        given = {key: getattr(self, key) for key in PRUNER_SETTINGS[self.name]}
        return {key: default if given[key] is None else given[key]
                for key, default in PRUNER_SETTINGS[self.name].items()}  # fmt: skip


def _pruner_shorthand(value: Any) -> Any:
    return {"name": value} if isinstance(value, str) else value


class SpaceDocument(Document):
    """What every space has: its name, env, objective, seed and leaderboard."""

    expected: ClassVar[str] = "a mapping of space keys"
    name: SweepName | None = None  # default: the file's name
    description: Text = ""
    source: Text = ""
    env: Annotated[EnvDocument, BeforeValidator(_env_shorthand)] = EnvDocument()
    seed: Seed = 0
    objective: Literal[OBJECTIVES] = "eval"
    eval_episodes: bounded(0, MAX_EVAL_EPISODES) = 100
    pruner: Annotated[PrunerDocument, BeforeValidator(_pruner_shorthand)] = PrunerDocument(
        name="none"
    )
    leaderboard: LeaderboardDocument = LeaderboardDocument()
    # each `sweeper run` of it claims no new trial after this long (``--time-limit``)
    time_limit: TimeLimit | None = None

    @model_validator(mode="after")
    def _evaluated(self) -> SpaceDocument:
        if self.objective == "eval" and self.eval_episodes == 0:
            raise ConfigError("eval_episodes", "expected a positive integer, got 0 "
                              "(the eval objective is their mean)")  # fmt: skip
        return self


def _agent_name(name: str) -> str:
    try:
        get_agent(name)  # imports an outside agent: its errors are one line too
    except ValueError as error:
        raise ConfigError("", str(error)) from None
    return name


AgentName = Annotated[Text, AfterValidator(_agent_name)]


def _objectives(objectives: dict[str, str]) -> dict[str, str]:
    """``objectives:``: two or more measures, each with its direction."""
    for name, direction in objectives.items():
        if name not in MEASURES:
            raise ConfigError(name, f"not a measure; expected one of {', '.join(MEASURES)}")
        if direction not in DIRECTIONS:
            raise ConfigError(name, f"expected maximize or minimize, got {show(direction)}")
    if len(objectives) < 2:
        raise ConfigError("", f"expected two or more measures, each with maximize or minimize "
                          f"(one is the objective: key), got {len(objectives)}")  # fmt: skip
    return objectives


Points = Annotated[list[dict[Text, Any]], Field(min_length=1, max_length=MAX_TRIALS)]


class SearchDocument(SpaceDocument):
    """A search over one agent's hyperparameters (``agent:``, ``params:``)."""

    agent: AgentName
    sampler: SamplerField = SamplerDocument(name="random")
    trials: Trials | None = None  # required, except by a grid (its size)
    experiments: Positive | None = None  # Gülsøy counted trials per experiment
    trials_per_experiment: Positive | None = None
    budget: BudgetDocument
    fixed: dict[Text, Any] = Field(default_factory=dict)
    params: dict[Text, Any] = Field(default_factory=dict)
    # sampler: grid over these configurations alone, in this order (not a product)
    points: Points | None = None
    # configurations (all or some of the searched values) the first slots train,
    # in order, before the sampler draws: warm starts (``Study.enqueue_trial``)
    enqueue: Points | None = None
    pbt: PBTDocument | None = None
    # each search trial trains this many seeds side by side and is scored on them
    # together: their mean, or their interquartile mean (seed_score: iqm)
    seeds_per_trial: bounded(1, MAX_SEEDS_PER_TRIAL) = 1
    seed_score: Literal["mean", "iqm"] = "mean"
    # a multi-objective search: two or more measures, in order, each to maximize or
    # minimize; the sampler searches their Pareto front
    objectives: Annotated[dict[Text, Text], AfterValidator(_objectives)] | None = None

    @model_validator(mode="after")
    def _many_objectives(self) -> SearchDocument:
        sampler = self.sampler.name
        if self.objectives is None:
            if sampler == "nsga2":
                raise ConfigError("sampler", "nsga2 searches several objectives; list two or "
                                  "more under objectives")  # fmt: skip
            return self
        if sampler not in MULTI_OBJECTIVE_SAMPLERS:
            raise ConfigError("objectives", f"the {sampler} sampler searches one score; "
                              f"expected one of {', '.join(MULTI_OBJECTIVE_SAMPLERS)} "
                              "with objectives")  # fmt: skip
        if "seed_std" in self.objectives and self.seeds_per_trial < 2:
            raise ConfigError("objectives.seed_std", "the spread of a trial's seeds needs "
                              "seeds_per_trial of 2 or more")  # fmt: skip
        return self

    @model_validator(mode="after")
    def _enqueued(self) -> SearchDocument:
        if self.enqueue is not None and self.sampler.name in ("grid", "pbt"):
            what = (
                "a grid trains its own points (list them under points:)"
                if self.sampler.name == "grid"
                else "a pbt population draws its members"
            )
            raise ConfigError("enqueue", f"{what}; enqueue is for the random, tpe, cmaes, gp "
                              "and qmc samplers")  # fmt: skip
        return self

    @model_validator(mode="after")
    def _seeds(self) -> SearchDocument:
        if self.seeds_per_trial > 1 and self.sampler.name == "pbt":
            raise ConfigError("seeds_per_trial", "a pbt population trains each member on one "
                              "seed and replaces the weak; expected 1")  # fmt: skip
        if self.seed_score != "mean" and self.seeds_per_trial == 1:
            raise ConfigError("seed_score", f"{self.seed_score} of one seed is its score; "
                              "set seeds_per_trial to 2 or more")  # fmt: skip
        return self

    @model_validator(mode="after")
    def _population_based(self) -> SearchDocument:
        """``sampler: pbt`` and its ``pbt:`` settings go together, and what PBT
        cannot do is said here. Each trial of a pbt sweep is a whole population
        of ``pbt.population`` members."""
        if self.sampler.name == "pbt" and self.pbt is None:
            raise ConfigError("pbt", "missing; sampler: pbt needs its settings (at least "
                              "interval, in env steps)")  # fmt: skip
        if self.pbt is None:
            return self
        if self.sampler.name != "pbt":
            raise ConfigError("pbt", f"settings of sampler: pbt, but the sampler is "
                              f"{self.sampler.name}")  # fmt: skip
        if self.pruner.name != "none":
            raise ConfigError("pruner", "a pbt sweep replaces its weak members instead of "
                              "pruning them; expected none")  # fmt: skip
        budget = self.budget
        if budget.max_steps is None or budget.max_episodes is not None or (
                budget.stop_above is not None or budget.stop_below is not None):  # fmt: skip
            raise ConfigError("budget", "a pbt population trains in lockstep: expected "
                              "max_steps alone")  # fmt: skip
        if self.pbt.interval >= budget.max_steps:
            raise ConfigError("pbt.interval", f"must be below budget.max_steps "
                              f"({budget.max_steps}), got {self.pbt.interval}")  # fmt: skip
        for i, name in enumerate(self.pbt.mutate or ()):
            if name in PBT_FIXED_KEYS:
                raise ConfigError(
                    f"pbt.mutate[{i}]",
                    f"{name} fixes a member's networks or "
                    "replay memory, which members copy: it cannot be mutated",
                )
            if name not in self.params:
                raise ConfigError(f"pbt.mutate[{i}]", f"{show(name)} is not searched; "
                                  f"searched: {', '.join(self.params) or 'none'}")  # fmt: skip
        if self.pbt.mutate is not None and len(set(self.pbt.mutate)) != len(self.pbt.mutate):
            raise ConfigError("pbt.mutate", "a hyperparameter is named twice")
        if not self.mutated:
            fixed, carried = ", ".join(PBT_FIXED_KEYS), ", ".join(PBT_CARRIED_KEYS)
            raise ConfigError("params", "a pbt sweep needs a searched hyperparameter it may "
                              f"mutate (not one of {fixed}; {carried} only if named in "
                              "pbt.mutate)")  # fmt: skip
        return self

    @property
    def mutated(self) -> list[str]:
        """The hyperparameters PBT mutates: as named, or every searched one but those
        fixed or carried (``PBT_FIXED_KEYS``, ``PBT_CARRIED_KEYS``)."""
        if self.pbt is None:
            return []
        if self.pbt.mutate is not None:
            return list(self.pbt.mutate)
        return [name for name in self.params if name not in PBT_FIXED_KEYS + PBT_CARRIED_KEYS]

    @model_validator(mode="after")
    def _points(self) -> SearchDocument:
        """``points:`` is a grid of the configurations listed, each trained once in
        the order given: every point sets the same hyperparameters, none twice."""
        if self.points is None:
            return self
        if self.sampler.name != "grid":
            raise ConfigError("points", f"a list of configurations for sampler: grid, but "
                              f"the sampler is {self.sampler.name}")  # fmt: skip
        if self.params:
            raise ConfigError("params", "points lists the configurations; a grid takes "
                              "params or points, not both")  # fmt: skip
        names = list(self.points[0])
        for i, point in enumerate(self.points):
            if not point:
                raise ConfigError(f"points[{i}]", "expected a mapping of hyperparameters "
                                  "to values, got an empty one")  # fmt: skip
            if sorted(point) != sorted(names):
                raise ConfigError(f"points[{i}]", f"sets {', '.join(sorted(point))}; every "
                                  f"point sets the same as points[0]: "
                                  f"{', '.join(sorted(names))}")  # fmt: skip
        for key in self.fixed.keys() & set(names):
            raise ConfigError(f"points[0].{key}", "also set under fixed; a parameter is "
                              "either fixed or searched")  # fmt: skip
        return self

    @model_validator(mode="after")
    def _trials(self) -> SearchDocument:
        experiments, per = self.experiments, self.trials_per_experiment
        if (experiments is None) != (per is None):
            missing = "trials_per_experiment" if per is None else "experiments"
            raise ConfigError(missing, "experiments and trials_per_experiment go together")
        if experiments is not None and self.trials not in (None, experiments * per):
            raise ConfigError("trials", "expected experiments x trials_per_experiment = "
                              f"{experiments * per}, got {self.trials}")  # fmt: skip
        for key in self.fixed.keys() & self.params.keys():
            raise ConfigError(f"params.{key}", "also set under fixed; "
                              "a parameter is either fixed or searched")  # fmt: skip
        if self.sampler.name != "grid" and self.planned is None:
            raise ConfigError("trials", f"missing; the {self.sampler.name} sampler needs a number "
                              "of trials")  # fmt: skip
        return self

    @property
    def planned(self) -> int | None:
        """The trials asked for (``trials``, or experiments x trials per experiment)."""
        if self.experiments is not None:
            return self.experiments * self.trials_per_experiment
        return self.trials


class ArmDocument(Document):
    """One agent of a comparison, at its own settings (and budget)."""

    fixed: dict[Text, Any] = Field(default_factory=dict)
    budget: BudgetDocument | None = None


def _arms_given(value: Any) -> Any:
    """``agents: {random: }``: an agent at its defaults (nothing is an empty mapping)."""
    if isinstance(value, dict):
        return {agent: {} if arm is None else arm for agent, arm in value.items()}
    return value


class ComparisonDocument(SpaceDocument):
    """Agents side by side (``agents:``), one grid point each, on the same episodes."""

    sampler: Literal["grid"] = "grid"
    trials: Positive | None = None  # one per agent
    budget: BudgetDocument | None = None  # for agents that give none
    agents: Annotated[dict[Text, ArmDocument], Field(min_length=1),
                      BeforeValidator(_arms_given)]  # fmt: skip

    @model_validator(mode="before")
    @classmethod
    def _per_agent(cls, data: Any) -> Any:
        for key in ("agent", "params", "fixed"):
            if isinstance(data, dict) and key in data:
                raise ConfigError(key, "a comparison sets these per agent, under agents")
        return data

    @model_validator(mode="after")
    def _one_trial_each(self) -> ComparisonDocument:
        for agent in self.agents:
            try:
                _agent_name(agent)
            except ConfigError as error:
                raise ConfigError(f"agents.{agent}", error.message) from None
        if self.trials is not None and self.trials != len(self.agents):
            raise ConfigError("trials", "a comparison has one trial per agent "
                              f"({len(self.agents)})")  # fmt: skip
        return self


def _kind(data: Any) -> str:
    return ":comparison" if isinstance(data, dict) and "agents" in data else ":search"


# A space file, of either kind (told apart by its "agents" key).
AnySpaceDocument = Annotated[
    Annotated[SearchDocument, Tag(":search")] | Annotated[ComparisonDocument, Tag(":comparison")],
    Discriminator(_kind),
]


# A misspelt key at the top is named with every key a space of either kind may have.
SearchDocument.unknown_key = ComparisonDocument.unknown_key = (
    "unknown key; expected one of "
    + ", ".join(sorted({*SearchDocument.model_fields, *ComparisonDocument.model_fields}))
)
