"""Search spaces: YAML in, a validated ``SearchSpace`` out.

Everything is checked once, here, before anything runs or is written: unknown
keys, wrong types, empty choice lists, bad ranges, and every value a searched
parameter can take is built into a real agent config so the agent's own
validation speaks too. The YAML is read strictly (``SpaceLoader``: no aliases,
no repeated keys), the env must suit the agent (``AgentSpec.env_problem``),
counts are bounded and a trial must fit in this machine's memory. Each problem
is one ``SpaceError`` naming the file, the key and what was expected, with at
most a short excerpt of the offending value (``agents.config.show``).

A space file looks like this (see ``search_spaces/`` for real ones)::

    agent: dqn
    sampler: random            # random | grid | tpe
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
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import optuna
import yaml

from agents import AGENTS, Budget, ConfigError, EnvSpec, get_agent, make_config
from agents.base import env_dims
from agents.config import clip, coerce, describe, field_types, show

SPACES_DIR = Path(__file__).resolve().parents[2] / "search_spaces"
SAMPLERS = ("random", "grid", "tpe")
PRUNERS = ("none", "median")
OBJECTIVES = ("eval", "train_last100")
NAME_PATTERN = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")

TOP_KEYS = {
    "name", "description", "source", "agent", "env", "sampler", "trials", "experiments",
    "trials_per_experiment", "seed", "budget", "objective", "eval_episodes", "pruner", "fixed",
    "params", "leaderboard", "agents",
}  # fmt: skip
ARM_KEYS = {"fixed", "budget"}
BUDGET_KEYS = {"max_steps", "max_episodes", "stop_above", "stop_below", "window"}
RANGE_KEYS = {"low", "high", "log", "step"}

# Upper bounds on counts, checked before anything is planned. An Optuna study holds
# every trial in memory (and every worker loads them all to claim one), so a sweep
# has at most MAX_TRIALS search trials; the re-runs are a study too, so
# MAX_LEADERBOARD_TOP x MAX_LEADERBOARD_SEEDS stays within MAX_TRIALS. Evaluation
# episodes are played in full and kept per trial; 10,000 is 100 times the usual.
MAX_TRIALS = 100_000
MAX_LEADERBOARD_TOP = 1_000
MAX_LEADERBOARD_SEEDS = 100
MAX_EVAL_EPISODES = 10_000
# A space is a page of YAML (the shipped ones are under 3 KiB); a bigger file is
# not one, and is refused before it is read into memory.
MAX_SPACE_BYTES = 1 << 20


class SpaceError(ValueError):
    """A malformed search space: one line naming the file, the key and what was expected."""

    def __init__(self, source: str, key: str, message: str) -> None:
        super().__init__(f"{source}: {clip(key)}: {message}")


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

    def to_dict(self) -> dict[str, Any]:
        if self.choices:
            return {"choices": list(self.choices)}
        out: dict[str, Any] = {"low": self.low, "high": self.high, "log": self.log}
        if self.step is not None:
            out["step"] = self.step
        return out


@dataclass(frozen=True)
class Arm:
    """One agent of a comparison space, at its own settings and budget."""

    fixed: dict[str, Any]
    budget: Budget

    def to_dict(self) -> dict[str, Any]:
        return {"fixed": dict(self.fixed), "budget": self.budget.to_dict()}


@dataclass(frozen=True)
class SearchSpace:
    """A validated search space. ``trials`` is the planned number of search trials."""

    name: str
    source_file: str
    agent: str
    env: EnvSpec
    sampler: str
    trials: int
    seed: int
    budget: Budget
    objective: str = "eval"
    eval_episodes: int = 100
    pruner: str = "none"
    fixed: dict[str, Any] = field(default_factory=dict)
    params: tuple[Param, ...] = ()
    leaderboard_top: int = 10
    leaderboard_seeds: int = 5
    trials_per_experiment: int | None = None
    description: str = ""
    source: str = ""
    arms: dict[str, Arm] = field(default_factory=dict)  # a comparison: agent name -> arm

    def suggest(self, trial: optuna.Trial) -> dict[str, Any]:
        """Ask the trial for a value of every searched parameter."""
        return {p.name: p.suggest(trial) for p in self.searched}

    @property
    def searched(self) -> tuple[Param, ...]:
        """The searched parameters; a comparison searches over its agents."""
        if self.arms:
            return (Param("agent", choices=tuple(self.arms)),)
        return self.params

    def setup(self, params: Mapping[str, Any]) -> tuple[str, dict[str, Any], Budget]:
        """(agent, config values, budget) of a trial with these searched values."""
        if self.arms:
            arm = self.arms[params["agent"]]
            return params["agent"], dict(arm.fixed), arm.budget
        return self.agent, {**self.fixed, **params}, self.budget

    @property
    def agents(self) -> tuple[str, ...]:
        return tuple(self.arms) or (self.agent,)

    def grid(self) -> dict[str, list[Any]]:
        return {p.name: list(p.choices) for p in self.searched}

    def label(self, number: int, params: Mapping[str, Any] | None = None) -> str:
        """How a trial is named in reports: seed 001 counted 'experiment 13, trial 10';
        a comparison names its agent."""
        if self.arms and params:
            return str(params["agent"])
        if self.trials_per_experiment:
            experiment, trial = divmod(number, self.trials_per_experiment)
            return f"exp {experiment + 1} trial {trial + 1}"
        return f"trial {number}"

    @property
    def reruns(self) -> int:
        return self.leaderboard_top * self.leaderboard_seeds

    @property
    def solved_threshold(self) -> float | None:
        """The env's own 'solved' return (200 for LunarLander), if it declares one."""
        threshold = gym.spec(self.env.id).reward_threshold
        return None if threshold is None else float(threshold)

    def to_dict(self) -> dict[str, Any]:
        """The resolved space: what ``sweeper plan`` prints and a sweep records."""
        out: dict[str, Any] = {
            "name": self.name,
            "agent": self.agent,
            "env": self.env.to_dict(),
            "sampler": self.sampler,
            "trials": self.trials,
            "seed": self.seed,
            "budget": self.budget.to_dict(),
            "objective": self.objective,
            "eval_episodes": self.eval_episodes,
            "pruner": self.pruner,
            "fixed": dict(self.fixed),
            "params": {p.name: p.to_dict() for p in self.params},
            "leaderboard": {"top": self.leaderboard_top, "seeds": self.leaderboard_seeds},
        }
        if self.arms:
            del out["agent"], out["fixed"], out["params"], out["budget"]
            out["agents"] = {name: arm.to_dict() for name, arm in self.arms.items()}
        if self.trials_per_experiment:
            out["experiments"] = self.trials // self.trials_per_experiment
            out["trials_per_experiment"] = self.trials_per_experiment
        return out


def resolve_space_path(name_or_path: str) -> Path:
    """A space given by name (``random_dqn``) or by path (``my/space.yaml``)."""
    candidate = Path(name_or_path)
    if candidate.suffix in (".yaml", ".yml") or "/" in name_or_path:
        if not candidate.is_file():
            raise SpaceError(name_or_path, "file", "no such search space file")
        return candidate
    for folder in (Path.cwd() / "search_spaces", SPACES_DIR):
        path = folder / f"{name_or_path}.yaml"
        if path.is_file():
            return path
    known = ", ".join(available_spaces()) or "none"
    raise SpaceError(name_or_path, "space", f"unknown search space; known spaces: {known}")


def available_spaces() -> list[str]:
    names = {p.stem for p in SPACES_DIR.glob("*.yaml")}
    names |= {p.stem for p in (Path.cwd() / "search_spaces").glob("*.yaml")}
    return sorted(names)


def load_space(name_or_path: str) -> SearchSpace:
    """Read and validate a search space, to plan or run it. Raises ``SpaceError``."""
    path = resolve_space_path(name_or_path)
    data = _load_document(path, ())
    return parse_space(data, source=str(path), default_name=path.stem, check_memory=True)


class RefusedYAML(yaml.MarkedYAMLError):
    """Valid YAML that a search space may not use; ``problem`` says what, at ``problem_mark``."""

    def __init__(self, mark: yaml.Mark, problem: str) -> None:
        super().__init__(problem=problem, problem_mark=mark)


class SpaceLoader(yaml.SafeLoader):
    """PyYAML's safe loader, made strict where a space must not be ambiguous or huge.

    - No aliases (``*name``). Aliases of aliases expand exponentially (a "billion
      laughs" file of a few hundred bytes is a list of 10^9 items once printed or
      saved); nothing shipped uses them, and ``extends:`` is how spaces share
      settings. Anchors alone are harmless and ignored.
    - No key twice in one mapping: PyYAML keeps the last one without a word.
    - An integer too long for Python to read is an error at its line, not a crash.
    """

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise RefusedYAML(
                event.start_mark,
                f"YAML aliases (*{clip(event.anchor, 30)}) are not allowed in a search space; "
                "write the value out, or share settings with extends:",
            )
        return super().compose_node(parent, index)

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # a merge key (<<) may repeat; what it merges may be overridden
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node.start_mark.line)
            except TypeError:  # an unhashable key: PyYAML's own error says so below
                continue
            if first != key_node.start_mark.line:
                raise RefusedYAML(
                    key_node.start_mark,
                    f"duplicate key {show(key)} (first on line {first + 1}); "
                    "a key may appear once in a mapping",
                )
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        try:
            return super().construct_yaml_int(node)
        except ValueError:  # more digits than sys.get_int_max_str_digits()
            raise RefusedYAML(node.start_mark, "an integer too long to read") from None


SpaceLoader.add_constructor("tag:yaml.org,2002:int", SpaceLoader.construct_yaml_int)


def load_yaml(text: str) -> Any:
    """``text`` read as YAML by the strict ``SpaceLoader``; raises ``yaml.YAMLError``.
    Every YAML a user gives (space files, ``--set`` values) is read through here."""
    loader = SpaceLoader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


def _read_yaml(path: Path) -> Any:
    source = str(path)
    try:
        with path.open("rb") as file:
            raw = file.read(MAX_SPACE_BYTES + 1)
        if len(raw) > MAX_SPACE_BYTES:
            raise SpaceError(source, "file", "expected a search space of at most 1 MiB, got more")
        return load_yaml(raw.decode())
    except RefusedYAML as error:
        raise SpaceError(source, f"line {error.problem_mark.line + 1}", error.problem) from None
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else "yaml"
        problem = getattr(error, "problem", None) or str(error).splitlines()[0]
        raise SpaceError(source, where, f"not valid YAML ({clip(problem)})") from None
    except (OSError, UnicodeDecodeError) as error:
        reason = getattr(error, "strerror", None) or str(error)
        raise SpaceError(source, "file", f"cannot read ({clip(reason)})") from None


def _load_document(path: Path, chain: tuple[Path, ...]) -> Any:
    """The YAML document at ``path``, with ``extends: BASE`` resolved.

    A space that extends another takes the base's keys and overrides them:
    mappings merge key by key, anything else (lists included) is replaced.
    The base's ``name`` is never inherited. A base that is not a space is
    named, never shown: ``extends:`` may point at any file."""
    data = _read_yaml(path)
    if not isinstance(data, dict) or "extends" not in data:
        return data
    source = str(path)
    base_name = data.pop("extends")
    if not isinstance(base_name, str) or not base_name:
        raise SpaceError(source, "extends", f"expected the name of a space, got {_show(base_name)}")
    sibling = path.parent / f"{base_name}.yaml"
    try:
        base_path = sibling if sibling.is_file() else resolve_space_path(base_name)
    except SpaceError:
        raise SpaceError(source, "extends", f"no space named {show(base_name)}") from None
    if base_path.resolve() in chain or base_path.resolve() == path.resolve():
        raise SpaceError(source, "extends", f"{show(base_name)} extends itself (a cycle)")
    base = _load_document(base_path, (*chain, path.resolve()))
    if not isinstance(base, dict):
        raise SpaceError(
            source,
            "extends",
            f"{base_path} is not a search space (expected a mapping of space keys, "
            f"got {_kind(base)})",
        )
    if not all(isinstance(key, str) and key in TOP_KEYS for key in base):
        # A mapping, but not of space keys (any "key: value" file: /etc/shadow): its
        # keys are its content, so none is named.
        raise SpaceError(
            source, "extends", f"{base_path} is not a search space (it has keys no space has)"
        )
    base.pop("name", None)
    return _merge(base, data)


def _merge(base: dict, override: dict) -> dict:
    merged = dict(base)
    for key, value in override.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _merge(merged[key], value)
        else:
            merged[key] = value
    return merged


def parse_space(
    data: Any, *, source: str, default_name: str, check_memory: bool = False
) -> SearchSpace:
    """Validate an already-loaded YAML document (see module docstring).

    ``check_memory`` refuses a trial too large for this machine: on for a space
    about to be planned, off for one a sweep recorded (a report may be read on a
    smaller machine than the one that ran it)."""
    reader = _Reader(source, check_memory)
    top = reader.mapping(data, "space", TOP_KEYS)

    name = reader.get(top, "name", str, default_name)
    if not NAME_PATTERN.match(name) or name in (".", ".."):
        raise SpaceError(
            source,
            "name",
            "expected letters, digits, '_', '-' or '.', "
            f"not starting with '.' or '-', got {show(name)}",
        )
    if "agents" in top:
        return _parse_comparison(reader, top, name)
    agent = reader.get(top, "agent", str)
    if agent not in AGENTS:
        raise SpaceError(source, "agent", f"expected one of {', '.join(AGENTS)}, got {show(agent)}")

    env, dims = _parse_env(reader, top.get("env"), (agent,))
    sampler = reader.choice(top, "sampler", SAMPLERS, "random")
    pruner = reader.choice(top, "pruner", PRUNERS, "none")
    objective = reader.choice(top, "objective", OBJECTIVES, "eval")
    seed = _parse_seed(reader, top)
    eval_episodes = reader.positive(top, "eval_episodes", 100, allow_zero=objective != "eval",
                                    maximum=MAX_EVAL_EPISODES)  # fmt: skip

    config_type = get_agent(agent).config_type
    fixed = _parse_fixed(reader, top.get("fixed"), config_type)
    params = _parse_params(reader, top.get("params"), config_type, fixed)
    _check_configs(reader, agent, fixed, params, dims)

    trials, per_experiment = _parse_trials(reader, top, sampler, params)
    budget = _parse_budget(reader, top.get("budget"))
    top_n, seeds = _parse_leaderboard(reader, top, default_top=10)

    return SearchSpace(
        name=name, source_file=source, agent=agent, env=env, sampler=sampler, trials=trials,
        seed=seed, budget=budget, objective=objective, eval_episodes=eval_episodes,
        pruner=pruner, fixed=fixed, params=params, leaderboard_top=top_n,
        leaderboard_seeds=seeds, trials_per_experiment=per_experiment,
        description=reader.get(top, "description", str, ""),
        source=reader.get(top, "source", str, ""),
    )  # fmt: skip


def _parse_comparison(reader: _Reader, top: dict, name: str) -> SearchSpace:
    """A space with ``agents:`` instead of ``agent:``: one grid point per agent, each at
    its own fixed settings and budget, all evaluated on the same episodes."""
    source = reader.source
    for key in ("agent", "params", "fixed"):
        if key in top:
            raise SpaceError(source, key, "a comparison sets these per agent, under agents")
    sampler = reader.choice(top, "sampler", ("grid",), "grid")
    raw = reader.mapping(top["agents"], "agents")
    if not raw:
        raise SpaceError(source, "agents", "expected at least one agent")
    default_budget = top.get("budget")
    arms, configs = {}, {}
    for agent, spec in raw.items():
        key = f"agents.{agent}"
        if agent not in AGENTS:
            raise SpaceError(source, key, f"unknown agent; expected one of {', '.join(AGENTS)}")
        spec = reader.mapping(spec, key, ARM_KEYS)
        fixed = _parse_fixed(reader, spec.get("fixed"), get_agent(agent).config_type,
                             prefix=f"{key}.fixed")  # fmt: skip
        try:
            configs[agent] = make_config(agent, fixed)
        except ConfigError as error:
            raise SpaceError(source, f"{key}.fixed.{error.key}", error.message) from None
        budget_spec = spec.get("budget", default_budget)
        budget = (_parse_budget(reader, budget_spec, prefix=f"{key}.budget")
                  if budget_spec is not None else get_agent(agent).default_budget)  # fmt: skip
        arms[agent] = Arm(fixed, budget)
    env, dims = _parse_env(reader, top.get("env"), tuple(arms))
    for agent, config in configs.items():
        _check_memory(reader, f"agents.{agent}.fixed", agent, config, dims)
    trials = reader.positive(top, "trials", None)
    if trials is not None and trials != len(arms):
        raise SpaceError(source, "trials", f"a comparison has one trial per agent ({len(arms)})")
    objective = reader.choice(top, "objective", OBJECTIVES, "eval")
    top_n, seeds = _parse_leaderboard(reader, top, default_top=len(arms))
    first = next(iter(arms))
    return SearchSpace(
        name=name, source_file=source, agent=first, env=env,
        sampler=sampler, trials=len(arms), seed=_parse_seed(reader, top),
        budget=arms[first].budget, objective=objective,
        eval_episodes=reader.positive(top, "eval_episodes", 100, maximum=MAX_EVAL_EPISODES),
        pruner=reader.choice(top, "pruner", PRUNERS, "none"),
        leaderboard_top=top_n, leaderboard_seeds=seeds,
        description=reader.get(top, "description", str, ""),
        source=reader.get(top, "source", str, ""), arms=arms,
    )  # fmt: skip


class _Reader:
    """Typed access to YAML mappings, raising SpaceError with the key path."""

    def __init__(self, source: str, check_memory: bool = False) -> None:
        self.source = source
        self.check_memory = check_memory

    def fail(self, key: str, message: str) -> SpaceError:
        return SpaceError(self.source, key, message)

    def mapping(self, value: Any, key: str, allowed: set[str] | None = None) -> dict[str, Any]:
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a mapping, got {_show(value)}")
        for k in value:
            if not isinstance(k, str):
                raise self.fail(key, f"keys must be strings, got {_show(k)}")
            if allowed is not None and k not in allowed:
                prefix = "" if key == "space" else f"{key}."
                raise self.fail(
                    f"{prefix}{k}", f"unknown key; expected one of {', '.join(sorted(allowed))}"
                )
        return value

    def get(self, data: dict, key: str, kind: type, default: Any = ..., prefix: str = "") -> Any:
        if key not in data or data[key] is None:
            if default is ...:
                raise self.fail(prefix + key, f"missing; expected {describe(kind)}")
            return default
        try:
            return coerce(kind, data[key])
        except ValueError as error:
            raise self.fail(prefix + key, str(error)) from None

    def choice(self, data: dict, key: str, allowed: tuple[str, ...], default: str) -> str:
        value = self.get(data, key, str, default)
        if value not in allowed:
            raise self.fail(key, f"expected one of {', '.join(allowed)}, got {show(value)}")
        return value

    def positive(
        self,
        data: dict,
        key: str,
        default: int | None,
        *,
        key_prefix: str = "",
        allow_zero: bool = False,
        maximum: int | None = None,
    ) -> Any:
        value = self.get(data, key, int, default, prefix=key_prefix)
        if value is not None and (value < 0 or (value == 0 and not allow_zero)):
            bound = "non-negative" if allow_zero else "positive"
            raise self.fail(key_prefix + key, f"expected a {bound} integer, got {value}")
        if value is not None and maximum is not None and value > maximum:
            raise self.fail(key_prefix + key, f"expected at most {maximum}, got {show(value)}")
        return value


def _kind(value: Any) -> str:
    """What a value is, without any of it: ``nothing``, ``a str``, ``a list``."""
    return "nothing" if value is None else f"a {type(value).__name__}"


def _show(value: Any) -> str:
    """A value's type and a short excerpt of it (``agents.config.show``): ``list [1, 2]``."""
    return "nothing" if value is None else f"{type(value).__name__} {show(value)}"


def _parse_env(
    reader: _Reader, value: Any, agents: tuple[str, ...]
) -> tuple[EnvSpec, tuple[int, int]]:
    """The env, built once: its kwargs must suit it and it must suit every agent.
    Returns it with its ``(obs_dim, n_actions)``, for the memory check."""
    if value is None:
        value = {}
    if isinstance(value, str):
        value = {"id": value}
    env = reader.mapping(value, "env", {"id", "kwargs"})
    env_id = reader.get(env, "id", str, EnvSpec().id, prefix="env.")
    kwargs = reader.mapping(env.get("kwargs"), "env.kwargs")
    if env_id not in gym.registry:
        raise reader.fail("env.id", f"unknown Gymnasium environment {show(env_id)}")
    try:
        spec = EnvSpec(env_id, kwargs)
    except ConfigError as error:
        raise reader.fail(f"env.{error.key}", error.message) from None
    try:
        instance = spec.make()
    except Exception as error:  # the env's own constructor rejects bad kwargs
        raise reader.fail("env.kwargs", f"{env_id} rejected them: {clip(str(error))}") from None
    try:
        for agent in agents:
            problem = get_agent(agent).env_problem(env_id, instance)
            if problem:
                raise reader.fail("env", problem)
        return spec, env_dims(instance)
    finally:
        instance.close()


def _parse_fixed(
    reader: _Reader, value: Any, config_type: type, prefix: str = "fixed"
) -> dict[str, Any]:
    fixed = reader.mapping(value, prefix)
    types_ = field_types(config_type)
    out = {}
    for key, raw in fixed.items():
        if key not in types_:
            raise reader.fail(
                f"{prefix}.{key}",
                f"unknown hyperparameter of {config_type.__name__}"
                f"; known: {', '.join(sorted(types_))}",
            )
        try:
            out[key] = coerce(types_[key], raw)
        except ValueError as error:
            raise reader.fail(f"{prefix}.{key}", str(error)) from None
    return out


def _parse_params(
    reader: _Reader, value: Any, config_type: type, fixed: dict[str, Any]
) -> tuple[Param, ...]:
    params = reader.mapping(value, "params")
    types_ = field_types(config_type)
    out = []
    for name, spec in params.items():
        key = f"params.{name}"
        if name not in types_:
            raise reader.fail(
                key,
                f"unknown hyperparameter of {config_type.__name__}; "
                f"known: {', '.join(sorted(types_))}",
            )
        if name in fixed:
            raise reader.fail(key, "also set under fixed; a parameter is either fixed or searched")
        kind = types_[name]
        if isinstance(spec, list):
            spec = {"choices": spec}
        if isinstance(spec, dict) and "choices" in spec:
            out.append(_parse_choices(reader, key, name, spec, kind))
        elif isinstance(spec, dict):
            out.append(_parse_range(reader, key, name, spec, kind))
        else:
            raise reader.fail(
                key,
                "expected a list of choices or a mapping with "
                f"choices, or low/high; got {_show(spec)}",
            )
    return tuple(out)


def _parse_choices(reader: _Reader, key: str, name: str, spec: dict, kind: Any) -> Param:
    reader.mapping(spec, key, {"choices"})
    raw = spec["choices"]
    if not isinstance(raw, list) or not raw:
        raise reader.fail(f"{key}.choices", f"expected a non-empty list, got {_show(raw)}")
    values = []
    for i, item in enumerate(raw):
        try:
            value = coerce(kind, item)
        except ValueError as error:
            raise reader.fail(f"{key}.choices[{i}]", str(error)) from None
        if isinstance(value, tuple):
            raise reader.fail(f"{key}.choices[{i}]", "list-valued parameters cannot be searched")
        values.append(value)
    if len(set(values)) != len(values):
        raise reader.fail(f"{key}.choices", f"duplicate choices in {show(raw)}")
    return Param(name, choices=tuple(values))


def _parse_range(reader: _Reader, key: str, name: str, spec: dict, kind: Any) -> Param:
    reader.mapping(spec, key, RANGE_KEYS)
    integer = kind is int
    if kind not in (int, float):
        raise reader.fail(key, f"a range needs a numeric parameter; {name} is {describe(kind)}")
    number = int if integer else float
    low = reader.get(spec, "low", number, prefix=f"{key}.")
    high = reader.get(spec, "high", number, prefix=f"{key}.")
    log = reader.get(spec, "log", bool, False, prefix=f"{key}.")
    step = reader.get(spec, "step", number, None, prefix=f"{key}.")
    if low > high:
        raise reader.fail(key, f"low ({low}) must not exceed high ({high})")
    if log and low <= 0:
        raise reader.fail(f"{key}.low", f"a log-scale range needs low > 0, got {low}")
    if step is not None and step <= 0:
        raise reader.fail(f"{key}.step", f"expected a positive step, got {step}")
    if step is not None and log:
        raise reader.fail(f"{key}.step", "step cannot be combined with log: true")
    return Param(name, low=low, high=high, log=log, step=step, integer=integer)


def _check_configs(
    reader: _Reader,
    agent: str,
    fixed: dict[str, Any],
    params: tuple[Param, ...],
    dims: tuple[int, int],
) -> None:
    """Build the config for the fixed values and every extreme a parameter can take
    (with the others fixed), so the agent's own validation speaks, and check that a
    trial of each fits in this machine's memory."""
    try:
        config = make_config(agent, fixed)
    except ConfigError as error:
        raise reader.fail(f"fixed.{error.key}", error.message) from None
    _check_memory(reader, "fixed", agent, config, dims)
    for param in params:
        values = param.choices or (param.low, param.high)
        for value in values:
            try:
                config = make_config(agent, {**fixed, param.name: value})
            except ConfigError as error:
                where = f"params.{param.name}" if error.key == param.name else f"fixed.{error.key}"
                message = f"{error.message} (with {param.name}={show(value)})"
                raise reader.fail(where, message) from None
            _check_memory(reader, f"params.{param.name}", agent, config, dims)


def _check_memory(
    reader: _Reader, key: str, agent: str, config: Any, dims: tuple[int, int]
) -> None:
    """Refuse a config whose trial cannot fit in memory: planned, every trial would fail."""
    problem = reader.check_memory and get_agent(agent).memory_problem(config, dims)
    if problem:
        raise reader.fail(key, problem)


def _parse_seed(reader: _Reader, top: dict) -> int:
    """The sweep seed: NumPy's SeedSequence takes no negative entropy."""
    seed = reader.get(top, "seed", int, 0)
    if seed < 0:
        raise reader.fail("seed", f"expected a non-negative integer, got {seed}")
    return seed


def _parse_leaderboard(reader: _Reader, top: dict, default_top: int) -> tuple[int, int]:
    """(top, seeds): how many best configurations are re-run, over how many seeds."""
    board = reader.mapping(top.get("leaderboard", {}), "leaderboard", {"top", "seeds"})
    top_n = reader.positive(board, "top", default_top, key_prefix="leaderboard.",
                            allow_zero=True, maximum=MAX_LEADERBOARD_TOP)  # fmt: skip
    seeds = reader.positive(board, "seeds", 5, key_prefix="leaderboard.",
                            maximum=MAX_LEADERBOARD_SEEDS)  # fmt: skip
    return top_n, seeds


def _parse_trials(
    reader: _Reader, top: dict, sampler: str, params: tuple[Param, ...]
) -> tuple[int, int | None]:
    experiments = reader.positive(top, "experiments", None)
    per_experiment = reader.positive(top, "trials_per_experiment", None)
    if (experiments is None) != (per_experiment is None):
        missing = "trials_per_experiment" if per_experiment is None else "experiments"
        raise reader.fail(missing, "experiments and trials_per_experiment go together")
    trials = reader.positive(top, "trials", None)
    if experiments is not None:
        if trials is not None and trials != experiments * per_experiment:
            raise reader.fail(
                "trials",
                f"expected experiments x trials_per_experiment = "
                f"{experiments * per_experiment}, got {trials}",
            )
        trials = experiments * per_experiment
    if sampler == "grid":
        ranged = [p.name for p in params if not p.choices]
        if ranged:
            raise reader.fail(f"params.{ranged[0]}", "the grid sampler needs a list of choices")
        if not params:
            raise reader.fail("params", "the grid sampler needs at least one parameter")
        size = math.prod(len(p.choices) for p in params)
        if size > MAX_TRIALS:
            raise reader.fail("params", f"the grid has {size} points; a sweep has at most "
                              f"{MAX_TRIALS} trials")  # fmt: skip
        if trials is not None and trials != size:
            raise reader.fail("trials", f"the grid has {size} points; omit trials or set {size}")
        return size, per_experiment
    if trials is None:
        raise reader.fail("trials", f"missing; the {sampler} sampler needs a number of trials")
    if trials > MAX_TRIALS:
        raise reader.fail("trials", f"expected at most {MAX_TRIALS}, got {show(trials)}")
    return trials, per_experiment


def _parse_budget(reader: _Reader, value: Any, prefix: str = "budget") -> Budget:
    data = reader.mapping(value, prefix, BUDGET_KEYS)
    if not data:
        raise reader.fail(prefix, "missing; expected max_steps and/or max_episodes")
    dot = f"{prefix}."
    steps = reader.positive(data, "max_steps", None, key_prefix=dot)
    episodes = reader.positive(data, "max_episodes", None, key_prefix=dot)
    if steps is None and episodes is None:
        raise reader.fail(prefix, "expected max_steps and/or max_episodes")
    above = reader.get(data, "stop_above", float, None, prefix=dot)
    below = reader.get(data, "stop_below", float, None, prefix=dot)
    if above is not None and below is not None and below >= above:
        raise reader.fail(f"{dot}stop_below", f"must be below stop_above ({above}), got {below}")
    window = reader.positive(data, "window", 100, key_prefix=dot)
    return Budget(steps, episodes, above, below, window)
