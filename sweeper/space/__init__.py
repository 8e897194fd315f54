"""Search spaces: YAML in, a validated ``Space`` out.

Everything is checked once, here, before anything runs or is written: the file
is read strictly (``files``), its shape, types and bounds by one pydantic model
per kind of space (``schema``), then what depends on the agent: its
hyperparameters' names and types, every value a searched parameter can take
built into a real agent config (so the agent's own validation speaks too), the
env suiting the agent (``AgentSpec.env_problem``) and a trial fitting in this
machine's memory. Each problem is one ``SpaceError`` naming the file, the key
and what was expected, with at most a short excerpt of the offending value.

A space file looks like this (see ``search_spaces/`` for real ones)::

    agent: dqn
    sampler: random            # random | grid | tpe | pbt
    trials: 400                # or experiments x trials_per_experiment
    seed: 1
    budget: {max_steps: 500000}
    fixed: {epsilon_decay: 0.995}
    params:
      lr: [0.005, 0.001]       # a list is a categorical choice
      gamma: {low: 0.9, high: 0.999, log: true}
    leaderboard: {top: 15, seeds: 5}
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym

from agents import AGENTS, get_agent, make_config, plugins
from agents.base import (
    Budget,
    EnvSpec,
    EpisodeCapWarning,
    env_dims,
    format_bytes,
    machine_memory,
    trial_memory,
)
from agents.config import config_values, field_types
from agents.pbt import Mutable, PBTPlan
from agents.validation import ConfigError, clip, describe, schema_type, show, show_typed, validate
from sweeper.space.files import (
    SPACES_DIR,
    SpaceError,
    available_spaces,
    load_yaml,
    read_document,
    resolve_space_path,
)
from sweeper.space.model import (
    PBT,
    Arm,
    ComparisonSpace,
    Param,
    Pruner,
    Race,
    SearchSpace,
    Space,
)
from sweeper.space.schema import (
    DEFAULT_WORKERS,
    MAX_EVAL_EPISODES,
    MAX_TRIALS,
    NUMERIC_SAMPLERS,
    PBT_FIXED_KEYS,
    AnySpaceDocument,
    ChoicesDocument,
    ComparisonDocument,
    EnvDocument,
    IntRangeDocument,
    LeaderboardDocument,
    PrunerDocument,
    RangeDocument,
    SamplerDocument,
    SearchDocument,
    Trials,
)

DEFAULT_TOP = 10  # best configurations re-run, unless the space says (a comparison: all)


def load_space(name_or_path: str, *, workers: int | None = None, seed: int | None = None,
               check_memory: bool = True) -> Space:  # fmt: skip
    """Read and validate a search space, to plan or run it with ``workers`` worker
    processes (``parse_space``); ``seed`` in place of the file's ``seed:`` (``sweeper
    run --seed``), checked with the rest; ``check_memory`` False to read one without
    planning it on this machine. Raises ``SpaceError``."""
    path = resolve_space_path(name_or_path)
    data = read_document(path)
    if seed is not None and isinstance(data, dict):
        data = {**data, "seed": seed}
    return parse_space(data, source=str(path), default_name=path.stem,
                       check_memory=check_memory, workers=workers)  # fmt: skip


def parse_space(data: Any, *, source: str, default_name: str, check_memory: bool = False,
                workers: int | None = None) -> Space:  # fmt: skip
    """Validate an already-loaded YAML document (see module docstring).

    ``check_memory`` refuses a trial too large for this machine: on for a space
    about to be planned, off for one a sweep recorded (a report may be read on a
    smaller machine than the one that ran it). A PBT sweep's worker trains a
    population of its own, so ``workers`` of them (None: ``sweeper run``'s
    default, ``DEFAULT_WORKERS``) train up to as many populations at once."""
    try:
        document = validate(AnySpaceDocument, data)
        common = _common(document, source, document.name or default_name)
        if isinstance(document, ComparisonDocument):
            return _comparison(document, common, check_memory)
        return _search(document, common, check_memory, workers)
    except ConfigError as error:
        raise SpaceError(source, error.key or "space", error.message) from None


def _common(document: Any, source: str, name: str) -> dict[str, Any]:
    """The fields every kind of space takes from its document as they are."""
    return dict(
        name=name, source_file=source, seed=document.seed,
        sampler=document.sampler if isinstance(document.sampler, str) else document.sampler.name,
        objective=document.objective, eval_episodes=document.eval_episodes,
        leaderboard_seeds=document.leaderboard.seeds,
        leaderboard_confirm=document.leaderboard.confirm,
        leaderboard_race=_race(document.leaderboard),
        time_limit=document.time_limit,
        description=document.description, source=document.source,
    )  # fmt: skip


def _race(board: LeaderboardDocument) -> Race | None:
    race = board.race
    if race is None:
        return None
    return Race(race.max_seeds, race.confidence, race.round or board.seeds)


def _search(document: SearchDocument, common: dict[str, Any], check_memory: bool,
            workers: int | None) -> SearchSpace:  # fmt: skip
    config_type = get_agent(document.agent).config_type
    env, dims = build_env(document.env, (document.agent,))
    fixed, config = _fixed(document.agent, document.fixed, "fixed")
    points = _points(document.agent, fixed, document.points or [])
    searched = _point_choices(points) if points else document.params
    params = tuple(_param(config_type, name, spec) for name, spec in searched.items())
    if check_memory:
        _check_memory("fixed", document.agent, config, dims)
    _check_configs(document.agent, fixed, params, dims, check_memory)
    top = document.leaderboard.top
    budget = document.budget.budget()
    pbt = _pbt(document, params)
    trials = _planned(document, params)
    if pbt is not None and check_memory:
        _check_population_memory(document.agent, fixed, params, dims, pbt.population,
                                 trials, workers)  # fmt: skip
    _check_sampler(document.sampler, params)
    enqueue = _enqueued(document.agent, fixed, params, document.enqueue or [], trials)
    if document.seeds_per_trial > 1 and check_memory:
        _check_seeds_memory(document.agent, fixed, params, dims, document.seeds_per_trial)
    return SearchSpace(
        **common, agent=document.agent, env=env, trials=trials,
        pruner=_pruner(document.pruner, document.agent, budget, trials),
        budget=budget, fixed=fixed, params=params,
        trials_per_experiment=document.trials_per_experiment, pbt=pbt, points=points,
        leaderboard_top=DEFAULT_TOP if top is None else top,
        seeds_per_trial=document.seeds_per_trial, seed_score=document.seed_score,
        sampler_settings=document.sampler.settings, enqueue=enqueue,
        objectives=_objectives(document.objectives, env),
    )  # fmt: skip


def _objectives(objectives: dict[str, str] | None, env: EnvSpec) -> tuple[tuple[str, str], ...]:
    """``objectives:`` as (measure, direction) pairs, in order; steps_to_threshold needs
    the env's solved threshold."""
    if objectives and "steps_to_threshold" in objectives and env.solved_threshold is None:
        raise ConfigError("objectives.steps_to_threshold", f"{env.id} has no solved threshold "
                          "(reward_threshold) to count the steps to")  # fmt: skip
    return tuple((objectives or {}).items())


def _enqueued(agent: str, fixed: dict[str, Any], params: tuple[Param, ...],
              enqueue: list[dict[str, Any]], trials: int) -> tuple[dict, ...]:  # fmt: skip
    """``enqueue:``, each configuration inside the space (each value one of its
    parameter's choices, or within its range), no more than the trials planned
    (``_configurations``). A configuration may set some searched values only: the
    sampler draws the others."""
    if len(enqueue) > trials:
        raise ConfigError("enqueue", f"{len(enqueue)} configurations, more than the {trials} "
                          "trials planned")  # fmt: skip
    searched = {param.name: param for param in params}

    def inside(name: str, value: Any) -> str | None:
        if name not in searched:
            return f"not a searched parameter; searched: {', '.join(searched) or 'none'}"
        return searched[name].outside(value)

    return _configurations(agent, fixed, enqueue, "enqueue", inside)


def _check_sampler(sampler: SamplerDocument, params: tuple[Param, ...]) -> None:
    """A sampler that draws numbers only (CMA-ES, quasi-Monte Carlo) refuses a list of
    choices: Optuna would draw it at random behind its back."""
    if sampler.name not in NUMERIC_SAMPLERS:
        return
    for param in params:
        if param.choices:
            raise ConfigError(f"params.{param.name}", f"a list of choices, which the "
                              f"{sampler.name} sampler cannot draw (it samples numeric ranges "
                              "only); give a range (low, high), or use the tpe, gp or random "
                              "sampler")  # fmt: skip


def _pbt(document: SearchDocument, params: tuple[Param, ...]) -> PBT | None:
    """Population-based training's settings, checked against the agent: its learner
    must let one member take another's state (``agents.pbt``)."""
    settings = document.pbt
    if settings is None:
        return None
    learner = get_agent(document.agent).learner
    if learner is None or not hasattr(learner, "inherit"):
        able = ", ".join(
            name
            for name, spec in AGENTS.items()
            if spec.learner is not None and hasattr(spec.learner, "inherit")
        )
        raise ConfigError("sampler", f"pbt needs an agent whose members can copy each other "
                          f"({able}); {document.agent} cannot")  # fmt: skip
    searched = {p.name: p for p in params}
    mutables = tuple(Mutable(name, p.choices, p.low, p.high, p.log, p.integer, p.step)
                     for name in document.mutated for p in [searched[name]])  # fmt: skip
    carried = tuple(p.name for p in params
                    if p.name not in document.mutated and p.name not in PBT_FIXED_KEYS)  # fmt: skip
    return PBT(settings.population,
               PBTPlan(settings.interval, mutables, settings.quantile,
                       settings.resample_probability, tuple(settings.perturb),
                       settings.eval_episodes, settings.replay, carried=carried))  # fmt: skip


def _comparison(
    document: ComparisonDocument, common: dict[str, Any], check_memory: bool
) -> ComparisonSpace:
    """One grid point per agent, each at its own fixed settings and budget."""
    env, dims = build_env(document.env, tuple(document.agents))
    arms = {}
    for agent, arm in document.agents.items():
        key = f"agents.{agent}"
        fixed, config = _fixed(agent, arm.fixed, f"{key}.fixed")
        if check_memory:
            _check_memory(f"{key}.fixed", agent, config, dims)
        budget = arm.budget or document.budget
        arms[agent] = Arm(fixed, budget.budget() if budget else get_agent(agent).budget_for(env))
    if document.pruner.name != "none":
        raise ConfigError("pruner", "a comparison trains one trial per agent: nothing to prune")
    top = document.leaderboard.top
    return ComparisonSpace(
        **common, env=env, trials=len(arms), arms=arms,
        leaderboard_top=len(arms) if top is None else top,
    )  # fmt: skip


def _pruner(document: PrunerDocument, agent: str, budget: Budget, trials: int) -> Pruner:
    """The space's pruner, checked against its agent, budget and ``trials``: it
    compares trials on greedy evaluations at env-step checkpoints, which the
    population engine runs, and must be able to stop a trial at one of them."""
    settings = document.settings
    if document.name == "none":
        return Pruner()
    if get_agent(agent).learner is None:
        engine = ", ".join(name for name, spec in AGENTS.items() if spec.learner is not None)
        raise ConfigError("pruner", f"the {document.name} pruner needs an agent that trains in "
                          f"the population engine ({engine}); {agent} trains alone")  # fmt: skip
    steps = budget.max_steps
    if steps is None:
        raise ConfigError("pruner", f"the {document.name} pruner compares trials at env steps; "
                          "the budget needs max_steps")  # fmt: skip
    if document.name == "hyperband":
        top = settings["max_resource"]
        if top is not None and top > steps:
            raise ConfigError("pruner.max_resource", f"must not exceed budget.max_steps "
                              f"({steps}), got {top}")  # fmt: skip
        low = settings["min_resource"]
        if top is not None and top <= low < steps:
            raise ConfigError("pruner.max_resource", f"must be above pruner.min_resource "
                              f"({low}), got {top}")  # fmt: skip
        settings["max_resource"] = top or steps
    pruner = Pruner(document.name, settings, document.eval_episodes)
    checkpoints = pruner.checkpoints(steps)
    rate = settings.get("min_early_stopping_rate")
    if not checkpoints and rate and settings["min_resource"] < steps:
        rungs = Pruner(document.name, {**settings, "min_early_stopping_rate": 0}).checkpoints(steps)
        raise ConfigError("pruner.min_early_stopping_rate", f"its first rung (min_resource x "
                          f"reduction_factor^rate) must be below budget.max_steps ({steps}), "
                          f"so that trials are evaluated before they end; expected at most "
                          f"{len(rungs) - 1}, got {rate}")  # fmt: skip
    if not checkpoints:
        key = "interval_steps" if document.name == "median" else "min_resource"
        raise ConfigError(f"pruner.{key}", f"must be below budget.max_steps ({steps}), so that "
                          f"trials are evaluated before they end, got {settings[key]}")  # fmt: skip
    warmup = settings.get("n_warmup_steps", 0)
    if warmup > checkpoints[-1]:
        raise ConfigError("pruner.n_warmup_steps", f"no checkpoint is at or past it, so the "
                          f"median pruner could never stop a trial (the last is at "
                          f"{checkpoints[-1]} of budget.max_steps {steps}); expected at most "
                          f"{checkpoints[-1]}, got {warmup}")  # fmt: skip
    bootstrap = settings.get("bootstrap_count", 0)
    if bootstrap >= trials:
        raise ConfigError("pruner.bootstrap_count", f"a rung promotes a trial only once more "
                          f"than bootstrap_count trials have reached it, and the sweep has "
                          f"{trials}, so every trial would be pruned at its first rung; "
                          f"expected at most {trials - 1}, got {bootstrap}")  # fmt: skip
    return pruner


def build_env(document: EnvDocument, agents: tuple[str, ...]) -> tuple[EnvSpec, tuple[int, int]]:
    """The env, built once: its kwargs must suit it and it must suit every agent.
    Returns it with its ``(obs_dim, n_actions)``, for the memory check. The one
    rule for a space's ``env:`` and ``sweeper train --env``."""
    package, env_id = document.package, document.id
    if ":" in env_id:  # Gymnasium's module:EnvId
        named, env_id = env_id.split(":", 1)
        if package not in (None, named):
            raise ConfigError("env.package", f"{show(package)} differs from the module "
                              f"{show(named)} that env.id names")  # fmt: skip
        package = named
    if package is not None:
        try:
            plugins.import_module(package, package)
        except plugins.PluginError as error:
            raise ConfigError("env.package", str(error)) from None
    if env_id not in gym.registry:
        hint = "" if package else " (a package that registers it goes under env.package)"
        raise ConfigError("env.id", f"unknown Gymnasium environment {show(env_id)}{hint}")
    try:
        spec = EnvSpec(env_id, document.kwargs, package, document.solved)
    except ConfigError as error:
        raise ConfigError(f"env.{error.key}", error.message) from None
    try:
        instance = spec.make()
    except Exception as error:  # the env's own constructor rejects bad kwargs
        raise ConfigError("env.kwargs", f"{spec.id} rejected them: {clip(str(error))}") from None
    try:
        for agent in agents:
            problem = get_agent(agent).env_problem(spec.id, instance)
            if problem:
                raise ConfigError("env", problem)
        cap = spec.episode_cap()
        if cap is not None:
            warnings.warn(EpisodeCapWarning(
                f"env {spec.id} sets no episode limit: its episodes are cut at {cap:,} steps "
                "(env kwargs max_episode_steps: N sets another)"), stacklevel=2)  # fmt: skip
        return spec, env_dims(instance)
    finally:
        instance.close()


def _fixed(agent: str, values: dict[str, Any], key: str) -> tuple[dict[str, Any], Any]:
    """The fixed values typed as the agent's config declares them, and the config
    they make (so the agent's own checks have accepted them)."""
    try:
        fixed = config_values(get_agent(agent).config_type, values)
        return fixed, make_config(agent, fixed)
    except ConfigError as error:
        raise ConfigError(f"{key}.{error.key}", error.message) from None


def _param(config_type: type, name: str, spec: Any) -> Param:
    """One searched parameter: a list of choices (or ``{choices: [...]}``), or a range."""
    key = f"params.{name}"
    types_ = field_types(config_type)
    if name not in types_:
        raise ConfigError(key, f"unknown hyperparameter of {config_type.__name__}; "
                          f"known: {', '.join(sorted(types_))}")  # fmt: skip
    kind = types_[name]
    if isinstance(spec, list):
        spec = {"choices": spec}
    if isinstance(spec, dict) and "choices" in spec:
        raw = validate(ChoicesDocument, spec, key).choices
        values = tuple(
            validate(schema_type(kind), item, f"{key}.choices[{i}]") for i, item in enumerate(raw)
        )
        for i, value in enumerate(values):
            if isinstance(value, tuple):
                raise ConfigError(
                    f"{key}.choices[{i}]", "list-valued parameters cannot be searched"
                )
        if len(set(values)) != len(values):
            raise ConfigError(f"{key}.choices", f"duplicate choices in {show(raw)}")
        return Param(name, choices=values)
    if isinstance(spec, dict):
        if kind not in (int, float):
            raise ConfigError(key, f"a range needs a numeric parameter; {name} is "
                              f"{describe(schema_type(kind))}")  # fmt: skip
        bounds = validate(IntRangeDocument if kind is int else RangeDocument, spec, key)
        return Param(name, low=bounds.low, high=bounds.high, log=bounds.log, step=bounds.step,
                     integer=kind is int)  # fmt: skip
    raise ConfigError(key, "expected a list of choices or a mapping with choices, or low/high; "
                      f"got {show_typed(spec)}")  # fmt: skip


def _check_configs(
    agent: str,
    fixed: dict[str, Any],
    params: tuple[Param, ...],
    dims: tuple[int, int],
    check_memory: bool,
) -> None:
    """Build the config for every extreme a parameter can take (with the others
    fixed), so the agent's own validation speaks, and check that a trial of each
    fits in this machine's memory."""
    for param, value in _extremes(params):
        try:
            config = make_config(agent, {**fixed, param.name: value})
        except ConfigError as error:
            where = f"params.{param.name}" if error.key == param.name else f"fixed.{error.key}"
            message = f"{error.message} (with {param.name}={show(value)})"
            raise ConfigError(where, message) from None
        if check_memory:
            _check_memory(f"params.{param.name}", agent, config, dims)


def _extremes(params: tuple[Param, ...]):
    """(param, value) for every value a searched parameter can take at its extremes:
    each of its choices, or its range's two ends."""
    for param in params:
        for value in param.choices or (param.low, param.high):
            yield param, value


def _check_population_memory(agent: str, fixed: dict[str, Any], params: tuple[Param, ...],
                             dims: tuple[int, int], size: int, trials: int,
                             workers: int | None) -> None:  # fmt: skip
    """Refuse PBT populations that cannot fit in memory: all the members of those
    trained at once (one a worker: ``min(workers, trials)``, ``workers`` None for
    the default), each counted at the largest any one searched value makes it,
    and twice over (a round's checkpoint copies every member's state)."""
    largest = _largest_trial(agent, fixed, params, dims)
    count = DEFAULT_WORKERS if workers is None else workers
    at_once = max(1, min(count, trials))
    needed, available = 2 * at_once * size * largest, machine_memory()
    if available is None or needed <= available:
        return
    what = f"{size} members"
    if at_once > 1:
        given = f"{count} workers by default" if workers is None else f"--workers {count}"
        what = f"{at_once} populations of {size} members trained at once (one a worker; {given})"
    raise ConfigError("pbt.population", f"{what} would need up to {format_bytes(needed)} of "
                      f"memory ({format_bytes(largest)} a member, twice for its round "
                      f"checkpoints), this machine has {format_bytes(available)}")  # fmt: skip


def _largest_trial(agent: str, fixed: dict[str, Any], params: tuple[Param, ...],
                   dims: tuple[int, int]) -> int:  # fmt: skip
    """The bytes of one run at the largest any one searched value makes it."""
    extremes = [{**fixed, param.name: value} for param, value in _extremes(params)]
    return max(sum(trial_memory(make_config(agent, values), *dims).values())
               for values in extremes or [fixed])  # fmt: skip


def _check_seeds_memory(agent: str, fixed: dict[str, Any], params: tuple[Param, ...],
                        dims: tuple[int, int], seeds: int) -> None:  # fmt: skip
    """Refuse a trial whose seeds cannot fit in memory together: they train side by
    side in one worker, each counted at the largest any one searched value makes it."""
    largest = _largest_trial(agent, fixed, params, dims)
    needed, available = seeds * largest, machine_memory()
    if available is not None and needed > available:
        raise ConfigError("seeds_per_trial", f"{seeds} seeds trained side by side would need "
                          f"up to {format_bytes(needed)} of memory ({format_bytes(largest)} "
                          f"a seed), this machine has {format_bytes(available)}")  # fmt: skip


def _check_memory(key: str, agent: str, config: Any, dims: tuple[int, int]) -> None:
    """Refuse a config whose trial cannot fit in memory: planned, every trial would fail."""
    problem = get_agent(agent).memory_problem(config, dims)
    if problem:
        raise ConfigError(key, problem)


def _points(agent: str, fixed: dict[str, Any], points: list[dict[str, Any]]
            ) -> tuple[dict[str, Any], ...]:  # fmt: skip
    """``points:`` (``_configurations``), none list-valued."""

    def searchable(name: str, value: Any) -> str | None:
        return "list-valued parameters cannot be searched" if isinstance(value, tuple) else None

    return _configurations(agent, fixed, points, "points", searchable)


def _configurations(agent: str, fixed: dict[str, Any], listed: list[dict[str, Any]], key: str,
                    check: Callable[[str, Any], str | None]) -> tuple[dict, ...]:  # fmt: skip
    """Configurations listed under ``key`` (``points:``, ``enqueue:``): each typed as
    the agent's config declares its values, checked whole by the agent (with the
    fixed values), each value by ``check`` (why it cannot be, or None), none listed
    twice."""
    typed: list[dict[str, Any]] = []
    for i, point in enumerate(listed):
        where = f"{key}[{i}]"
        try:
            values = config_values(get_agent(agent).config_type, point)
            make_config(agent, {**fixed, **values})
        except ConfigError as error:
            raise ConfigError(f"{where}.{error.key}", error.message) from None
        for name, value in values.items():
            problem = check(name, value)
            if problem:
                raise ConfigError(f"{where}.{name}", problem)
        if values in typed:
            raise ConfigError(where, f"the same configuration as {key}[{typed.index(values)}]")
        typed.append(values)
    return tuple(typed)


def _point_choices(points: tuple[dict[str, Any], ...]) -> dict[str, list[Any]]:
    """Each hyperparameter the points set, with the values they give it (in the order
    first given): what the study records as its distribution."""
    return {name: list(dict.fromkeys(point[name] for point in points)) for name in points[0]}


def _planned(document: SearchDocument, params: tuple[Param, ...]) -> int:
    """The search trials a space plans: as asked for, or a grid's size."""
    if document.sampler.name != "grid":
        return validate(Trials, document.planned, "trials")
    if document.points is not None:
        size = len(document.points)
        if document.planned is not None and document.planned != size:
            raise ConfigError("trials", f"points lists {size} configurations; omit trials "
                              f"or set {size}")  # fmt: skip
        return size
    ranged = [p.name for p in params if not p.choices]
    if ranged:
        raise ConfigError(f"params.{ranged[0]}", "the grid sampler needs a list of choices")
    if not params:
        raise ConfigError("params", "the grid sampler needs at least one parameter")
    size = math.prod(len(p.choices) for p in params)
    if size > MAX_TRIALS:
        raise ConfigError("params", f"the grid has {size} points; a sweep has at most "
                          f"{MAX_TRIALS} trials")  # fmt: skip
    if document.planned is not None and document.planned != size:
        raise ConfigError("trials", f"the grid has {size} points; omit trials or set {size}")
    return size


__all__ = [
    "MAX_EVAL_EPISODES",
    "MAX_TRIALS",
    "SPACES_DIR",
    "ComparisonSpace",
    "Param",
    "SearchSpace",
    "Space",
    "SpaceError",
    "available_spaces",
    "build_env",
    "load_space",
    "load_yaml",
    "parse_space",
]
