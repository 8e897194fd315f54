"""Population-based training on the population engine (Jaderberg et al. 2017).

A population of members trains side by side (``agents.population``). Every
``interval`` env steps, a *round*:

1. each member's running episode is cut, as a time limit would cut it, and its
   env reset with a seed of its own for that round (so a run restored from the
   round's checkpoint goes on exactly as the original: no env state to save);
2. each member's greedy policy plays the same ``eval_episodes`` episodes (new
   ones each round): its score, not the noisy training mean;
3. *exploit*: within each group of members of one network shape (weights
   copy only between networks of one shape), the bottom ``quantile`` take the
   whole learning state of a member drawn from the top ``quantile``:
   online and target networks, Adam's moments, the exploration state and
   counters, its replay memory (``replay: copy``; ``keep`` keeps one's
   own) and its hyperparameters, the ``carried`` ones included (searched,
   never mutated: gamma, unless a space mutates it). The member
   keeps its own generator, so that a copy and its source do not draw the same
   exploration and minibatches from there on;
4. *explore*: each hyperparameter in ``mutables`` of a member that copied is,
   with probability ``resample_probability``, drawn afresh from the space;
   else a numeric one is multiplied by a factor drawn from ``factors`` (0.8
   or 1.2) and kept inside its range, and a list of choices moves to a
   neighbouring choice;
5. the round's ``PBTCheckpoint`` (every member's state, the lineage, the
   generator) is handed to ``on_round``, which the sweeper writes atomically.

Every member's *lineage* is data: at step 0 and at every round, its score, the
hyperparameters it trains with from there on and whom it copied. Followed
back through its copies, a member's lineage is its *schedule*: the
hyperparameters its learning state trained with in each round's interval,
from the member whose start it goes back to (``member_schedule``). A schedule
can be *replayed* from scratch on a fresh seed (``replay_schedule``, which the
population engine applies), with no population around it, so a PBT answer can
be re-trained on fresh seeds like a fixed configuration (Jaderberg et al. also
report such replays of a found schedule).

Where this differs from the paper: members are stepped in lockstep, so every
member is "ready" at once (its asynchronous readiness does not arise);
truncation selection is taken within a network shape; a member whose learning
diverged stays in the population and ranks last at the next round, so that it
is replaced rather than lost.

Agents never write files: checkpoints leave through ``on_round`` as plain
data (``PBTCheckpoint.to_plain``: dicts, lists, numbers and tensors, which
``torch.load(weights_only=True)`` reads back without running code).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from agents.base import Budget, EnvSpec, Reporter, RunResult, Schedule, derive_seed
from agents.evaluation import evaluate
from agents.population import MemberRecord, Population, StackedLearner
from agents.validation import is_integer, is_number, show

ReplayRule = Literal["copy", "keep"]
# Streams of a population's seeds, so that no two uses collide.
EVALUATIONS, RESETS, DRAWS = 1, 2, 3


@dataclass(frozen=True)
class Mutable:
    """A hyperparameter PBT may change, and the space it stays in: a list of
    ``choices`` (in their order), or a range ``low``..``high`` (log-scaled,
    integer, on a grid of ``step``)."""

    name: str
    choices: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False
    step: float | None = None  # a range's grid: low, low + step, ...

    def sample(self, rng: np.random.Generator) -> Any:
        """A value drawn afresh from the space."""
        if self.choices:
            return self.choices[int(rng.integers(len(self.choices)))]
        assert self.low is not None and self.high is not None
        if self.log:
            value = math.exp(rng.uniform(math.log(self.low), math.log(self.high)))
        else:
            value = float(rng.uniform(self.low, self.high))
        return self._inside(value)

    def perturb(self, value: Any, factors: Sequence[float], rng: np.random.Generator) -> Any:
        """``value`` moved: to a neighbouring choice, or times one of ``factors`` (an
        integer at least one notch, unless at its bound)."""
        if self.choices:
            here = self.choices.index(value)
            if len(self.choices) == 1:
                return value
            step = 1 if rng.random() < 0.5 else -1
            if not 0 <= here + step < len(self.choices):
                step = -step  # at an end, the only neighbour
            return self.choices[here + step]
        factor = float(factors[int(rng.integers(len(factors)))])
        moved = self._inside(float(value) * factor)
        if self.integer and moved == value and factor != 1.0:
            # a small integer times 0.8 or 1.2 rounds back to itself: one notch instead
            notch = (self.step or 1) * (1 if factor > 1.0 else -1)
            moved = self._inside(float(value) + notch)
        return moved

    def _inside(self, value: float) -> Any:
        assert self.low is not None and self.high is not None
        if self.step:
            value = self.low + round((value - self.low) / self.step) * self.step
        value = min(max(value, self.low), self.high)
        if self.step and value > self.high - 1e-12 * abs(self.high):
            value = self.low + math.floor((self.high - self.low) / self.step) * self.step
        return round(value) if self.integer else float(value)


@dataclass(frozen=True)
class PBTPlan:
    """How a population is trained: see the module docstring."""

    interval: int
    mutables: tuple[Mutable, ...]
    quantile: float = 0.25
    resample_probability: float = 0.25
    factors: tuple[float, ...] = (0.8, 1.2)
    eval_episodes: int = 10
    replay: ReplayRule = "copy"
    seed: int = 0  # the exploit and explore draws, the rounds' evaluation episodes
    # hyperparameters members may differ in that are never mutated: a member that
    # copies takes its source's; the lineage records them with the mutated ones
    carried: tuple[str, ...] = ()

    @property
    def recorded(self) -> tuple[str, ...]:
        """The hyperparameters a member's lineage records: mutated, then carried."""
        return (*(m.name for m in self.mutables), *self.carried)

    def explore(self, params: Mapping[str, Any], rng: np.random.Generator) -> dict[str, Any]:
        """The hyperparameters a member that copied ``params`` trains with."""
        moved = dict(params)
        for mutable in self.mutables:
            if rng.random() < self.resample_probability:
                moved[mutable.name] = mutable.sample(rng)
            else:
                moved[mutable.name] = mutable.perturb(params[mutable.name], self.factors, rng)
        return moved

    def eval_seed(self, round_: int) -> int:
        """The first seed of round ``round_``'s shared evaluation episodes."""
        return derive_seed(self.seed, round_, EVALUATIONS)


def restart_seed(member_seed: int, round_: int) -> int:
    """The seed a member's env is reset with at round ``round_``."""
    return derive_seed(member_seed, round_, RESETS)


def member_schedule(lineage: Sequence[Mapping[str, Any]], members: int,
                    member: int) -> tuple[int, list[dict[str, Any]]]:  # fmt: skip
    """What ``member``'s learning state trained with, followed back through its
    copies: the member whose start it goes back to, and the hyperparameters in
    each round's interval (round 0 from step 0, round r from ``r x interval``).
    At a round where it copied another, its state before is that member's."""
    rounds = len(lineage) // members
    params: list[dict[str, Any]] = [{}] * rounds
    who = member
    for round_ in range(rounds - 1, -1, -1):
        entry = lineage[round_ * members + who]
        params[round_] = dict(entry["params"])
        if entry["copied"] is not None:
            who = entry["copied"]
    return who, params


def schedule_changes(params: Sequence[Mapping[str, Any]]) -> list[tuple[int, dict[str, Any]]]:
    """(round, what changed) for each round of a schedule whose values differ from
    the round before (``member_schedule``'s params)."""
    changes = []
    for round_ in range(1, len(params)):
        moved = {k: v for k, v in params[round_].items() if params[round_ - 1].get(k) != v}
        if moved:
            changes.append((round_, moved))
    return changes


def replay_schedule(changes: Sequence[tuple[int, Mapping[str, Any]]], interval: int,
                    budget: Budget, seed: int) -> Schedule:  # fmt: skip
    """A schedule's replay on ``seed``: at every round below the budget, its episode
    cut and its env reset as ``train_pbt`` resets a member of that seed, and
    ``changes`` (``schedule_changes``) applied at theirs."""
    by_round = {int(round_): dict(moved) for round_, moved in changes}
    last = last_round(budget, interval)
    if any(not 1 <= r <= last for r in by_round):
        raise ValueError(f"a schedule's rounds must be in 1..{last}, got {sorted(by_round)}")
    return Schedule(tuple((r * interval, restart_seed(seed, r), by_round.get(r, {}))
                          for r in range(1, last + 1)))  # fmt: skip


def last_round(budget: Budget, interval: int) -> int:
    """The last round of a ``max_steps`` budget: its last boundary below the budget."""
    assert budget.max_steps is not None  # a PBT budget: max_steps alone
    return (budget.max_steps - 1) // interval


def copiers(members: int, quantile: float) -> int:
    """How many of ``members`` of one shape copy another each round (``pairs``)."""
    return math.floor(members * quantile)


def pairs(scores: Mapping[int, float], shapes: Mapping[int, Any], quantile: float,
          rng: np.random.Generator) -> list[tuple[int, int]]:  # fmt: skip
    """(member, source) for every member that copies this round: within each
    shape, the ``floor(n x quantile)`` lowest scores each copy one of as many
    highest, drawn uniformly (ties broken by member id, so the result is a
    function of the scores and the generator alone)."""
    chosen = []
    for shape in sorted({shapes[k] for k in scores}, key=repr):
        ranked = sorted((k for k in scores if shapes[k] == shape), key=lambda k: (scores[k], k))
        cut = copiers(len(ranked), quantile)
        if cut == 0:
            continue
        top = ranked[-cut:]
        for member in ranked[:cut]:
            chosen.append((member, top[int(rng.integers(len(top)))]))
    return chosen


CHECKPOINT_FIELDS = ("round", "learners", "records", "params", "lineage", "rng")
RECORD_FIELDS = tuple(f.name for f in dataclasses.fields(MemberRecord))
LINEAGE_KEYS = ("steps", "member", "score", "params", "copied")


@dataclass
class PBTCheckpoint:
    """A population at the end of a round: all that training on needs."""

    round: int
    learners: list[Any]  # each member's learner state, as plain data
    records: list[MemberRecord]
    params: list[dict[str, Any]]  # the hyperparameters each member trains with now
    lineage: list[dict[str, Any]]
    rng: dict

    def to_plain(self) -> dict[str, Any]:
        return {"round": self.round, "learners": self.learners,
                "records": [dataclasses.asdict(r) for r in self.records],
                "params": self.params, "lineage": self.lineage, "rng": self.rng}  # fmt: skip

    @classmethod
    def from_plain(cls, plain: Any) -> PBTCheckpoint:
        """A checkpoint back from ``to_plain``; ValueError naming what is not as
        ``to_plain`` writes it (whether it fits a population is ``check``'s to say)."""
        if not isinstance(plain, Mapping):
            raise ValueError(f"expected a dict of {', '.join(CHECKPOINT_FIELDS)}, got "
                             f"{type(plain).__name__}")  # fmt: skip
        for name in CHECKPOINT_FIELDS:
            if name not in plain:
                raise ValueError(f"no {name!r} in it")
            kind = dict if name == "rng" else list
            if name != "round" and not isinstance(plain[name], kind):
                raise ValueError(f"{name}: expected a {kind.__name__}, got "
                                 f"{type(plain[name]).__name__}")  # fmt: skip
        records = []
        for k, record in enumerate(plain["records"]):
            if not isinstance(record, Mapping) or set(record) != set(RECORD_FIELDS):
                raise ValueError(f"records[{k}]: expected a member's record of "
                                 f"{', '.join(RECORD_FIELDS)}")  # fmt: skip
            records.append(MemberRecord(**record))
        return cls(plain["round"], list(plain["learners"]), records, list(plain["params"]),
                   list(plain["lineage"]), plain["rng"])  # fmt: skip

    def check(self, configs: Sequence[Any], plan: PBTPlan, budget: Budget) -> None:
        """ValueError naming the first thing that ``train_pbt(configs, plan, budget)``
        could not have written at a round: the round is an integer in 1..the
        budget's last round; there are as many members' states, records and
        params as ``configs``; each record is at the round's env step; each
        member's params hold exactly ``plan.recorded``, each value inside the
        space (or a starting value); the lineage has every member's entry at step
        0 (its starting params) and at each round so far, in order, its last
        round's params those of ``params``; ``rng`` is a generator's state numpy
        takes. (Each member's state is the learner's to read: ``member_from_plain``,
        for the config it trains with, ``member_configs``.)"""
        size, start = len(configs), [_start(config, plan) for config in configs]
        last = last_round(budget, plan.interval)
        if not is_integer(self.round) or not 1 <= self.round <= last:
            raise ValueError(f"round: expected an integer in 1..{last}, got {self.round!r}")
        steps = self.round * plan.interval
        for name, found in (("learners", self.learners), ("records", self.records),
                            ("params", self.params)):  # fmt: skip
            if len(found) != size:
                raise ValueError(f"{name}: {len(found)} members, expected {size}")
        for k, record in enumerate(self.records):
            problem = _record_problem(record, steps)
            if problem:
                raise ValueError(f"records[{k}]: {problem}")
        for k, params in enumerate(self.params):
            problem = _params_problem(params, plan, start)
            if problem:
                raise ValueError(f"params[{k}]: {problem}")
        problem = lineage_problem(self.lineage, size, plan)
        if problem:
            raise ValueError(f"lineage: {problem}")
        if len(self.lineage) != size * (self.round + 1):
            raise ValueError(f"lineage: {len(self.lineage)} entries, expected {size} members "
                             f"x {self.round + 1} (step 0 and {self.round} rounds)")  # fmt: skip
        for i, entry in enumerate(self.lineage):
            problem = _entry_problem(entry, i, size, start)
            if problem:
                raise ValueError(f"lineage: entry {i}: {problem}")
        for k, params in enumerate(self.params):
            if self.lineage[size * self.round + k]["params"] != params:
                raise ValueError(f"params[{k}]: not those of round {self.round}'s lineage")
        try:
            np.random.default_rng().bit_generator.state = self.rng
        except (TypeError, ValueError, KeyError, OverflowError) as error:
            raise ValueError(f"rng: not a PCG64 generator's state ({error})") from None

    def member_configs(self, configs: Sequence[Any], plan: PBTPlan) -> list[Any]:
        """The config each member trains with at this round (the checkpoint ``check``ed
        for ``configs`` and ``plan``): its ``params`` applied to the config of the member
        whose state it holds, its own starting one, or where it copied a member, that
        member's then (a copy takes its source's whole state: what PBT never changes
        too, such as its network); with ``replay: keep`` it keeps its own replay
        memory, so its own ``buffer_size``."""
        size, now = len(configs), list(configs)
        for round_ in range(1, self.round + 1):
            before = list(now)
            for entry in self.lineage[round_ * size : (round_ + 1) * size]:
                k, source = entry["member"], entry["copied"]
                if source is not None:
                    now[k] = before[source]
                    if plan.replay == "keep" and hasattr(configs[k], "buffer_size"):
                        now[k] = dataclasses.replace(now[k], buffer_size=configs[k].buffer_size)
        return [dataclasses.replace(config, **params)
                for config, params in zip(now, self.params, strict=True)]  # fmt: skip


def lineage_problem(lineage: Any, members: int, plan: PBTPlan | None = None) -> str | None:
    """Why ``lineage`` is not the lineage of ``members`` members as ``train_pbt``
    records it, or None: a list of rounds (step 0 first, then later and later
    env steps below 2**63), each an entry of every member in order; an entry a
    dict of ``LINEAGE_KEYS``, its score a finite number or None, whom it copied a
    member or None, its params a dict of numbers, text or booleans, the same
    hyperparameters in every entry. With ``plan``: round r at env step
    ``r x interval``, the params those of ``plan.recorded``, each mutated one
    inside its space, and from round 1 on, each carried one a starting value (one
    of step 0's: ``_params_problem``)."""
    if not isinstance(lineage, list):
        return f"expected a list of entries, got {type(lineage).__name__}"
    if not lineage or len(lineage) % members:
        return f"{len(lineage)} entries, not rounds of {members} members"
    for i, entry in enumerate(lineage):
        problem = _lineage_entry_problem(entry, members, lineage, i)
        if problem is None:
            names = set(plan.recorded if plan is not None else lineage[0]["params"])
            if set(entry["params"]) != names:
                problem = f"params: expected {', '.join(sorted(names)) or 'none'}, got " + (
                    ", ".join(sorted(map(str, entry["params"]))) or "none")  # fmt: skip
        if problem is None and plan is not None:
            problem = _planned_entry_problem(entry, i, members, plan, lineage)
        if problem:
            return f"entry {i}: {problem}"
    return None


def _planned_entry_problem(entry: Mapping[str, Any], i: int, members: int, plan: PBTPlan,
                           lineage: list) -> str | None:  # fmt: skip
    """Why entry ``i`` (its shape checked) is not one ``train_pbt`` under ``plan``
    records: its round's env step, its params inside the space."""
    round_ = i // members
    if entry["steps"] != round_ * plan.interval:
        return f"steps: expected {round_ * plan.interval}, got {entry['steps']}"
    if round_ == 0:
        mutables = {m.name: m for m in plan.mutables}
        for name, value in entry["params"].items():
            if name in mutables and not _fits(mutables[name], value):
                return f"params: {name}: {show(value)} is not in its space"
        return None
    problem = _params_problem(entry["params"], plan, [e["params"] for e in lineage[:members]])
    return f"params: {problem}" if problem else None


def _lineage_entry_problem(entry: Any, members: int, lineage: list, i: int) -> str | None:
    """Why ``entry``, the ``i``-th of ``lineage``, is not one of its entries, or None
    (its params' names aside)."""
    if not isinstance(entry, Mapping):
        return f"expected an entry of {', '.join(LINEAGE_KEYS)}, got {type(entry).__name__}"
    for key in LINEAGE_KEYS:
        if key not in entry:
            return f"no {key!r} in it"
    for key in ("steps", "member", "copied"):
        value = entry[key]
        if key == "copied" and value is None:
            continue
        if not is_integer(value) or value < 0 or (key != "steps" and value >= members):
            bound = "" if key == "steps" else f" below {members}"
            return f"{key}: expected a non-negative integer{bound}, got {show(value)}"
    if entry["steps"] >= 2**63:
        return f"steps: expected an env step below 2**63, got {show(entry['steps'])}"
    if entry["score"] is not None and not finite_number(entry["score"]):
        return f"score: expected a finite number or none, got {show(entry['score'])}"
    if not isinstance(entry["params"], Mapping):
        return f"params: expected a dict, got {type(entry['params']).__name__}"
    for name, value in entry["params"].items():
        if not isinstance(value, str | bool) and not finite_number(value):
            return f"params: {name}: expected a number, text or a boolean, got {show(value)}"
    round_, member = divmod(i, members)
    if entry["member"] != member:
        return f"member: expected {member} (each round lists every member in order)"
    steps = lineage[round_ * members]["steps"]  # its round's first entry, checked before it
    if entry["steps"] != steps or (round_ == 0 and steps != 0) or (
            round_ > 0 and steps <= lineage[i - members]["steps"]):  # fmt: skip
        return f"steps: {entry['steps']} is not its round's (step 0, then later ones)"
    return None


def finite_number(value: Any) -> bool:
    """A number a float holds, not NaN or infinite (an integer of 400 digits is not)."""
    if not is_number(value):
        return False
    return math.isfinite(value) if isinstance(value, float) else abs(value) <= sys.float_info.max


def _start(config: Any, plan: PBTPlan) -> dict[str, Any]:
    """The hyperparameters a member's lineage starts with."""
    return {name: getattr(config, name) for name in plan.recorded}


def _record_problem(record: MemberRecord, steps: int) -> str | None:
    if not is_integer(record.steps) or record.steps != steps:
        return f"steps: expected {steps}, the round's, got {record.steps!r}"
    for name in ("scores", "losses", "lengths", "evaluations"):
        values = getattr(record, name)
        if name == "losses" and values is None:
            continue
        if not isinstance(values, list):
            return f"{name}: expected a list, got {type(values).__name__}"
        kind = is_integer if name == "lengths" else is_number
        if name != "evaluations" and not all(kind(v) for v in values):
            return f"{name}: expected a list of {'integers' if name == 'lengths' else 'numbers'}"
    if record.losses is not None and len(record.losses) != len(record.scores):
        return f"losses: {len(record.losses)} for {len(record.scores)} episodes"
    if not all(isinstance(e, list | tuple) and len(e) == 2 and all(map(is_number, e))
               for e in record.evaluations):  # fmt: skip
        return "evaluations: expected a list of (steps, score) pairs"
    return None


def _params_problem(params: Any, plan: PBTPlan, start: Sequence[Mapping[str, Any]]) -> str | None:
    """Why ``params`` are not hyperparameters a member of this plan trains with."""
    if not isinstance(params, Mapping) or set(params) != set(plan.recorded):
        got = (", ".join(sorted(map(str, params))) or "none" if isinstance(params, Mapping)
               else type(params).__name__)  # fmt: skip
        return f"expected the hyperparameters {', '.join(plan.recorded)}, got {got}"
    mutables = {m.name: m for m in plan.mutables}
    for name, value in params.items():
        starting = any(value == s[name] and type(value) is type(s[name]) for s in start)
        if not starting and (name not in mutables or not _fits(mutables[name], value)):
            where = "its space" if name in mutables else "the members' starting values"
            return f"{name}: {show(value)} is not in {where}"
    return None


def _fits(mutable: Mutable, value: Any) -> bool:
    """Whether ``value`` is one ``mutable`` can take (``sample`` or ``perturb``)."""
    if mutable.choices:
        return any(value == c and isinstance(value, bool) == isinstance(c, bool)
                   for c in mutable.choices)  # fmt: skip
    assert mutable.low is not None and mutable.high is not None
    if not is_number(value) or not mutable.low <= value <= mutable.high:
        return False
    if mutable.integer and not float(value).is_integer():
        return False
    if mutable.step:
        notches = (value - mutable.low) / mutable.step
        return abs(notches - round(notches)) <= 1e-6
    return True


def _entry_problem(entry: Mapping[str, Any], i: int, size: int,
                   start: Sequence[Mapping[str, Any]]) -> str | None:  # fmt: skip
    """Why lineage entry ``i`` (checked by ``lineage_problem`` for the plan) is not the
    one ``train_pbt`` records there: member ``i % size`` at round ``i // size``."""
    round_, member = divmod(i, size)
    if round_ == 0:
        if entry["score"] is not None or entry["copied"] is not None:
            return "a score or a copy at step 0"
        if entry["params"] != start[member]:
            return f"params: not member {member}'s starting hyperparameters"
        return None
    if entry["score"] is None:
        return "no score at a round"
    if entry["copied"] == member:
        return f"member {member} copied itself"
    return None


@dataclass
class PBTResult:
    """Every member's run (in member order) and the population's lineage."""

    results: list[RunResult]
    params: list[dict[str, Any]]  # each member's hyperparameters at the end
    lineage: list[dict[str, Any]]


RoundCallback = Callable[[PBTCheckpoint], None]


def train_pbt(
    learner: StackedLearner,
    configs: Sequence[Any],
    seeds: Sequence[int],
    env: EnvSpec,
    budget: Budget,
    plan: PBTPlan,
    reporters: Sequence[Reporter | None] | None = None,
    on_round: RoundCallback | None = None,
    resume: PBTCheckpoint | None = None,
) -> PBTResult:
    """Train ``configs`` (member k starts from ``configs[k]`` and ``seeds[k]``) as one
    population under ``plan``, for ``budget.max_steps`` env steps each; from
    ``resume`` (a round's checkpoint) when given.

    The learner must offer ``inherit(member, source, changes, replay)`` (a member
    takes another's learning state with its config changed) and
    ``member_from_plain`` (a state back from ``to_plain``): ``DQNLearner`` does."""
    if budget.max_steps is None or budget.max_episodes is not None:
        raise ValueError("population-based training needs a budget of max_steps alone")
    if not 0 < plan.interval < budget.max_steps:
        raise ValueError(f"interval must be below the budget's {budget.max_steps} steps")
    names = plan.recorded
    reporters = list(reporters or [None] * len(configs))
    population = Population(learner, env, keep_diverged=True)
    shapes = [network_shape(config) for config in configs]
    if resume is None:
        for config, seed, reporter in zip(configs, seeds, reporters, strict=True):
            population.admit(config, seed, budget, reporter)
        params = [{name: getattr(config, name) for name in names} for config in configs]
        lineage = [_entry(0, k, None, p, None) for k, p in enumerate(params)]
        rng = np.random.default_rng(derive_seed(plan.seed, 0, DRAWS))
        round_ = 0
    else:
        round_, params, lineage = resume.round, resume.params, list(resume.lineage)
        rng = np.random.default_rng()
        rng.bit_generator.state = resume.rng
        for k, (state, record) in enumerate(zip(resume.learners, resume.records, strict=True)):
            member = population.admit(None, seeds[k], budget, reporters[k],
                                      state=learner.member_from_plain(state))  # fmt: skip
            assert member == k  # ids are given out in order
            population.restore(k, record, restart_seed(seeds[k], round_))

    while population.running:
        boundary = (round_ + 1) * plan.interval
        while population.running and min(population.steps.values()) < boundary:
            population.step()
        if not population.running or boundary >= budget.max_steps:
            continue  # the last tick took everyone out
        round_ += 1
        live = sorted(population.members)
        for k in live:
            population.restart_episode(k, restart_seed(seeds[k], round_))
        scores = {k: float(evaluate(population.greedy_policy(k), env, plan.eval_episodes,
                                    plan.eval_seed(round_)).mean()) for k in live}  # fmt: skip
        # a member whose learning diverged ranks last, whatever its NaN weights scored
        ranking = {k: -math.inf if learner.diverged(k) else scores[k] for k in live}
        copies = dict(pairs(ranking, {k: shapes[k] for k in live}, plan.quantile, rng))
        for k in live:
            source = copies.get(k)
            if source is not None:
                params[k] = plan.explore(params[source], rng)
                learner.inherit(k, source, params[k], plan.replay)
            lineage.append(_entry(boundary, k, scores[k], params[k], source))
        if on_round is not None:
            on_round(_checkpoint(population, round_, params, lineage, rng))

    return PBTResult([population.results[k] for k in range(len(configs))], params, lineage)


def network_shape(config: Any) -> Any:
    """What a member's weights fit: the network its config builds."""
    sizes = getattr(config, "network_sizes", None)
    return sizes(0, 0) if sizes is not None else None


def _entry(steps: int, member: int, score: float | None, params: Mapping[str, Any],
           source: int | None) -> dict[str, Any]:  # fmt: skip
    return {"steps": steps, "member": member, "score": score, "params": dict(params),
            "copied": source}  # fmt: skip


def _checkpoint(population: Population, round_: int, params, lineage, rng) -> PBTCheckpoint:
    members = sorted(population.members)
    return PBTCheckpoint(round_, [population.export_member(k).to_plain() for k in members],
                         [population.record(k) for k in members], [dict(p) for p in params],
                         list(lineage), rng.bit_generator.state)  # fmt: skip
