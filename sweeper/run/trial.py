"""One trial, start to finish: build the config, train, evaluate, write artifacts.

``sweeper run`` (through the workers) and ``sweeper train`` both come here,
so a single run and a sweep trial produce exactly the same files.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents import Budget, EnvSpec, Reporter, RunResult, get_agent, make_config
from agents.base import Checkpoints, Episode, NullReporter, Schedule
from agents.config import config_to_dict
from agents.evaluation import evaluate
from agents.pbt import PBTResult, member_schedule, network_shape, schedule_changes
from agents.population import CheckpointGroup, Population
from sweeper.results import artifacts, intervals
from sweeper.results.trial_files import member_dir, seed_dir, write_lineage, write_trial
from sweeper.run.populations import PBTSpec, train_pbt_population

# Stop reasons that end a trial as PRUNED in the study: its score is not comparable.
PRUNED_REASONS = ("pruned", "diverged")


@dataclass(frozen=True)
class TrialSpec:
    """Everything one trial needs; plain data, so it crosses process boundaries."""

    agent: str
    values: dict[str, Any]  # config values: the space's fixed values and this trial's params
    env: EnvSpec
    budget: Budget
    seed: int
    eval_seed: int
    eval_episodes: int = 100
    objective: str = "eval"  # "eval": greedy evaluation mean; "train_last100", "train_best100"
    checkpoints: Checkpoints | None = None  # greedy evaluations for the pruner (population agents)
    pbt: PBTSpec | None = None  # a whole PBT population, trained as one trial
    schedule: Schedule | None = None  # a PBT member's schedule, replayed (a re-run)
    # a trial trained on several seeds (``seeds_per_trial``): all its run seeds, the
    # first ``seed``, and how their scores make the trial's ("mean" or "iqm");
    # empty: one run, on ``seed``
    seeds: tuple[int, ...] = ()
    seed_score: str = "mean"
    # a multi-objective search's measures (``sweeper.space.schema.MEASURES``), in order
    objectives: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)  # trial number, label, params...

    @property
    def run_seeds(self) -> tuple[int, ...]:
        """The seed of each of the trial's runs."""
        return self.seeds or (self.seed,)


@dataclass(frozen=True)
class TrialOutcome:
    objective: float | None  # None when pruned
    pruned: bool
    stop_reason: str
    steps: int
    episodes: int
    train_last100: float
    eval_mean: float | None
    wall_time_s: float  # from its admission to its artifacts written
    side_by_side: int = 1  # the most agents trained side by side with it (itself included)
    # [env steps, mean greedy return] at each checkpoint it reached; a pruned
    # trial stopped at the last one
    checkpoints: list[list[float]] = field(default_factory=list)
    # the best 100-episode moving average of its training returns (train_last100: the last)
    train_best100: float = math.nan
    # a PBT population: which member is best, each member's summary, and each
    # member's schedule (``schedules``), which its leaderboard replays
    best_member: int | None = None
    members: list[dict[str, Any]] = field(default_factory=list)
    schedules: list[dict[str, Any]] = field(default_factory=list)
    # a trial of several seeds: each seed's summary (seed, objective, eval_mean,
    # train_last100, train_best100, steps, episodes, stop_reason), in seed order;
    # then steps and episodes are their sums, the scores their ``seed_score``
    seeds: list[dict[str, Any]] = field(default_factory=list)
    # a multi-objective search: each of the spec's objectives measured (``_measured``;
    # None: not measured, such as steps_to_threshold never reached); empty when
    # pruned or none asked
    objectives: list[float | None] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def study_attrs(self) -> dict[str, Any]:
        """What the study keeps of it, as the trial's user attributes: every field
        but the objective and pruned (its value and state), the checkpoints (the
        pruner's intermediate values) and the members (in its files); a PBT
        population's best member, where it ended and every member's schedule (in
        the study, so that a leaderboard queued on any machine can replay them)."""
        elsewhere = ("objective", "pruned", "checkpoints", "best_member", "members", "schedules",
                     "seeds")  # fmt: skip
        kept = {key: value for key, value in self.to_dict().items() if key not in elsewhere}
        if self.seeds:
            kept["seeds"] = self.seeds
        if self.best_member is not None:
            kept["best_member"] = self.best_member
            kept["best_member_params"] = self.members[self.best_member]["end"]
            kept["schedules"] = self.schedules
        return kept


OutcomeCallback = Callable[[Any, TrialOutcome], None]


class TrialFailed(Exception):
    """Trials of a ``TrialPool`` whose own work raised: their agent, their env (in a
    population, only the member whose env broke), their evaluation or files.
    ``failures`` holds (tag, error) for each; the pool trains on without them."""

    def __init__(self, failures: list[tuple[Any, BaseException]]) -> None:
        super().__init__("; ".join(failure_reason(error) for _, error in failures))
        self.failures = failures


def failure_reason(error: BaseException) -> str:
    """Why a trial failed, in one line."""
    if isinstance(error, SystemExit):
        return f"its agent or env called sys.exit({error.code!r})"
    if isinstance(error, KeyboardInterrupt):
        return "its agent or env raised KeyboardInterrupt"
    if isinstance(error, ImpossibleResult):
        return str(error)
    return "".join(traceback.format_exception_only(error)).strip() or type(error).__name__


class TrialPool:
    """The trials one process is training, admitted at any time.

    Trials of agents that train in the population engine join one
    ``Population`` per agent and train side by side with whatever else is in
    it; each ``step()`` is one tick of every population. A trial of any other
    agent trains whole in the ``step()`` after its admission, alone. As each
    trial finishes it is evaluated and its artifacts written, then
    ``on_done(tag, outcome)`` is called with the tag it was admitted with.

    A trial whose own work raises (its admission, its agent's ``train``, its
    env, an impossible ``RunResult``, its evaluation or files) leaves the
    pool, and the ``step()`` it left in raises ``TrialFailed`` for it (with any
    others that failed in the same step); the rest train on. A full disk is no
    trial's fault: it is raised as it is.
    """

    def __init__(self, on_done: OutcomeCallback | None = None) -> None:
        self.on_done = on_done
        self.populations: dict[str, Population] = {}
        # (agent, member) -> its trial and which of the trial's seeds it trains
        self.members: dict[tuple[str, int], tuple[_Training, int]] = {}
        self.whole: list[_Training] = []  # trials trained whole, one a step(): no engine, or PBT
        self.failures: list[tuple[Any, BaseException]] = []  # since the last step()

    def __len__(self) -> int:
        return len(self.members) + len(self.whole)

    def admit(self, spec: TrialSpec, out_dir: Path, reporter: Reporter | None = None,
              tag: Any = None) -> None:  # fmt: skip
        with self._blame(tag):
            self._admit(spec, out_dir, reporter, tag)

    def _admit(self, spec: TrialSpec, out_dir: Path, reporter: Reporter | None, tag: Any) -> None:
        agent = get_agent(spec.agent)
        training = _Training(spec, make_config(spec.agent, spec.values), out_dir, reporter, tag,
                     time.perf_counter(), peak=1)  # fmt: skip
        if spec.schedule is not None:
            check_schedule(spec, training.config)
        if len(spec.run_seeds) > 1:
            if spec.pbt is not None or spec.schedule is not None:
                raise ValueError("a PBT population or a schedule trains on one seed")
            training.seeds = _Seeds(len(spec.run_seeds))
        if agent.learner is None or spec.pbt is not None:
            # trained alone (a PBT population: as its own population), after the
            # trials admitted before it
            self.whole.append(training)
            return
        population = self.populations.get(spec.agent)
        if population is None or population.env != spec.env:
            if population is not None and population.running:
                raise ValueError("trials of one agent trained together must share their env")
            population = Population(
                agent.learner(spec.env), spec.env, functools.partial(self._finish, spec.agent),
                on_error=functools.partial(self._broke, spec.agent))  # fmt: skip
            self.populations[spec.agent] = population
        if training.seeds is None:
            member = population.admit(training.config, spec.seed, spec.budget, reporter,
                                      spec.checkpoints, schedule=spec.schedule)  # fmt: skip
            self.members[(spec.agent, member)] = (training, 0)
        else:
            group = CheckpointGroup(reporter or NullReporter(), _SCORES[spec.seed_score])
            try:
                for index, seed in enumerate(spec.run_seeds):
                    member = population.admit(training.config, seed, spec.budget,
                                              _SeedReporter(reporter, training.seeds, index),
                                              spec.checkpoints, group=group)  # fmt: skip
                    self.members[(spec.agent, member)] = (training, index)
            except BaseException:  # its seeds admitted before stop at their episode's end
                training.seeds.failed = True
                raise
        for other, _ in self.members.values():
            other.peak = max(other.peak, len(self.members))

    def step(self) -> None:
        """One tick of every population, or one whole trial of an agent without one
        (``TrialFailed`` for the trials that failed in it, or at their admission)."""
        if not self.failures:
            self._step()
        if self.failures:
            failures, self.failures = self.failures, []
            raise TrialFailed(failures)

    def _step(self) -> None:
        if self.whole:
            training = self.whole.pop(0)
            spec = training.spec
            if spec.pbt is not None:
                with self._blame(training.tag):
                    trained = train_pbt_population(spec.agent, spec.env, spec.budget,
                                               spec.pbt, training.reporter,
                                               spec.meta.get("label", ""))  # fmt: skip
                    if _stopped(trained):  # its checkpoint is its retry's to go on from
                        outcome = _stopped_outcome(trained, training.start)
                    else:
                        outcome = _write_pbt_population(spec, trained, training.out_dir,
                                                        training.start)  # fmt: skip
                        spec.pbt.checkpoint.unlink(missing_ok=True)  # its files say it
                if self.failures:
                    return
                if self.on_done is not None:
                    self.on_done(training.tag, outcome)
                return
            with self._blame(training.tag):
                train = get_agent(spec.agent).train
                if training.seeds is None:
                    result = train(training.config, spec.env, spec.seed, spec.budget,
                                   training.reporter)  # fmt: skip
                else:  # one seed after the other
                    for index, seed in enumerate(spec.run_seeds):
                        training.seeds.results[index] = train(
                            training.config, spec.env, seed, spec.budget,
                            _SeedReporter(training.reporter, training.seeds, index))  # fmt: skip
            if not self.failures:
                self._done(training, result if training.seeds is None else None)
            return
        for population in self.populations.values():
            if population.running:
                population.step()

    @contextlib.contextmanager
    def _blame(self, tag: Any) -> Iterator[None]:
        """An error raised inside is trial ``tag``'s failure (``TrialFailed``), unless
        it is the disk's (``artifacts.is_disk_error``), which is raised as it is."""
        try:
            yield
        except Exception as error:
            if artifacts.is_disk_error(error):
                raise
            self.failures.append((tag, error))

    def _finish(self, agent: str, member: int, result: RunResult) -> None:
        training, index = self.members.pop((agent, member))
        seeds = training.seeds
        if seeds is None:
            self._done(training, result)
            return
        seeds.results[index] = result
        if len(seeds.results) == seeds.count and not seeds.failed:
            self._done(training, None)

    def _broke(self, agent: str, member: int, error: BaseException) -> None:
        """A member whose env raised has left its population: its trial failed (a
        trial of several seeds once: its other seeds stop at their episode's end)."""
        training, _ = self.members.pop((agent, member))
        if training.seeds is not None:
            if training.seeds.failed:
                return
            training.seeds.failed = True
        self.failures.append((training.tag, error))

    def _done(self, training: _Training, result: RunResult | None) -> None:
        """A trial's runs all finished (``result``: its one run's; None: its seeds')."""
        failed = len(self.failures)
        with self._blame(training.tag):
            if training.seeds is None:
                assert result is not None
                outcome = _evaluate_and_write(
                    training.spec,
                    training.config,
                    result,
                    training.out_dir,
                    training.start,
                    training.peak,
                )
            else:
                results = [training.seeds.results[i] for i in range(training.seeds.count)]
                outcome = _evaluate_and_write_seeds(training.spec, training.config, results,
                                                    training.out_dir, training.start,
                                                    training.peak)  # fmt: skip
        if len(self.failures) == failed and self.on_done is not None:
            self.on_done(training.tag, outcome)


def check_schedule(spec: TrialSpec, config: Any) -> None:
    """ValueError unless every config a trial's schedule changes to is one its agent
    takes, with the network and replay memory it starts with (a schedule from a
    damaged study would otherwise stop the worker's whole engine mid-tick)."""
    assert spec.schedule is not None
    if get_agent(spec.agent).learner is None:
        raise ValueError(f"a schedule needs an agent that trains in the population engine; "
                         f"{spec.agent} does not")  # fmt: skip
    values, shape = dict(spec.values), network_shape(config)
    for steps, _, changes in spec.schedule.rounds:
        values.update(changes)
        changed = make_config(spec.agent, values)
        if "buffer_size" in changes or network_shape(changed) != shape:
            raise ValueError(f"its schedule changes its network or replay memory at env step "
                             f"{steps}: {', '.join(sorted(changes))}")  # fmt: skip


@dataclass
class _Seeds:
    """A trial trained on several seeds: its runs' results, by seed index, as they
    finish; ``failed`` once one of them failed (the trial with it)."""

    count: int
    results: dict[int, RunResult] = field(default_factory=dict)
    failed: bool = False

    @property
    def over(self) -> bool:
        """Whether its other runs should stop: one failed, or one diverged (the
        trial is then not scored on the others alone)."""
        return self.failed or any(r.stop_reason == "diverged" for r in self.results.values())


class _SeedReporter:
    """What the run of one seed of a trial trained on several tells the trial's
    reporter: its first seed's progress and episodes (the trial's live line and
    TensorBoard run); it stops when the trial's reporter stops it or once another
    seed failed or diverged. Its checkpoints go to the trial's ``CheckpointGroup``."""

    def __init__(self, reporter: Reporter | None, seeds: _Seeds, index: int) -> None:
        self.reporter, self.seeds, self.index = reporter, seeds, index

    def report(self, value: float, episodes: int, steps: int) -> None:
        if self.reporter is not None and self.index == 0 and not self.seeds.over:
            self.reporter.report(value, episodes, steps)

    def episode(self, episode: Episode) -> None:
        forward = getattr(self.reporter, "episode", None)
        if forward is not None and self.index == 0 and not self.seeds.over:
            forward(episode)

    def should_stop(self) -> bool:
        stop = self.reporter is not None and self.reporter.should_stop()
        return stop or self.seeds.over


# How a trial's seeds' scores make its score (``seed_score``).
_SCORES: dict[str, Callable[[Sequence[float]], float]] = {
    "mean": lambda scores: float(np.mean(scores)),
    "iqm": intervals.iqm,
}


@dataclass
class _Training:
    spec: TrialSpec
    config: Any
    out_dir: Path
    reporter: Reporter | None
    tag: Any
    start: float
    peak: int  # the most trials trained side by side with it, itself included
    seeds: _Seeds | None = None  # a trial of several seeds


def run_trials(
    specs: Sequence[TrialSpec],
    out_dirs: Sequence[Path],
    reporters: Sequence[Reporter | None] | None = None,
    on_done: OutcomeCallback | None = None,
) -> list[TrialOutcome]:
    """Train, evaluate and write several trials, all admitted at once (``TrialPool``);
    ``on_done(k, outcome)`` is called as each finishes. Outcomes in ``specs`` order."""
    outcomes: dict[int, TrialOutcome] = {}

    def done(k: int, outcome: TrialOutcome) -> None:
        outcomes[k] = outcome
        if on_done is not None:
            on_done(k, outcome)

    pool = TrialPool(done)
    for k, (spec, out_dir) in enumerate(zip(specs, out_dirs, strict=True)):
        pool.admit(spec, out_dir, reporters[k] if reporters else None, tag=k)
    while len(pool) or pool.failures:  # a failed admission is raised by the next step
        pool.step()
    return [outcomes[k] for k in range(len(specs))]


def run_trial(spec: TrialSpec, out_dir: Path, reporter: Reporter | None = None) -> TrialOutcome:
    """Train and evaluate ``spec``; write its artifacts atomically into ``out_dir``."""
    return run_trials([spec], [out_dir], [reporter])[0]


def _evaluate_and_write(
    spec: TrialSpec, config: Any, result: RunResult, out_dir: Path, start: float, side_by_side: int
) -> TrialOutcome:
    check_result(result, spec)
    pruned = result.stop_reason in PRUNED_REASONS
    returns = (
        np.zeros(0)
        if pruned
        else evaluate(result.policy, spec.env, spec.eval_episodes, spec.eval_seed)
    )
    eval_mean = float(returns.mean()) if returns.size else None
    objective = None if pruned else _objective(spec.objective, result, eval_mean)
    outcome = TrialOutcome(
        objective=objective,
        pruned=pruned,
        stop_reason=result.stop_reason,
        steps=result.steps,
        episodes=result.episodes,
        train_last100=result.last100_mean,
        train_best100=result.best100_mean,
        eval_mean=eval_mean,
        wall_time_s=time.perf_counter() - start,
        side_by_side=side_by_side,
        checkpoints=[[steps, score] for steps, score in result.checkpoints],
    )
    if not pruned and spec.objectives:
        per_run = _measured(spec, result, eval_mean)
        outcome = dataclasses.replace(outcome, objectives=[
            outcome.wall_time_s if name == "wall_time_s" else per_run.get(name)
            for name in spec.objectives])  # fmt: skip
    _write(out_dir, spec, config, result, returns, outcome)
    return outcome


def _evaluate_and_write_seeds(spec: TrialSpec, config: Any, results: Sequence[RunResult],
                              out_dir: Path, start: float,
                              side_by_side: int) -> TrialOutcome:  # fmt: skip
    """A trial trained on several seeds, as ``_evaluate_and_write`` does one run:
    each seed evaluated on the trial's episodes and written under ``seeds/<i>/``;
    the trial's own files are its first seed's, with the trial's outcome. Its
    score is its ``seed_score`` of the seeds' objectives. If one seed diverged,
    the trial ends diverged (pruned), and if the pruner stopped them, pruned: it
    is never scored on fewer seeds than it has."""
    for result in results:
        check_result(result, spec)
    reasons = [result.stop_reason for result in results]
    reason = next((r for r in PRUNED_REASONS[::-1] if r in reasons), None)  # diverged first
    evaluations = [np.zeros(0) if reason else
                   evaluate(result.policy, spec.env, spec.eval_episodes, spec.eval_seed)
                   for result in results]  # fmt: skip
    means = [float(returns.mean()) if returns.size else None for returns in evaluations]
    score = _SCORES[spec.seed_score]
    wall = time.perf_counter() - start
    outcomes = []
    for result, mean in zip(results, means, strict=True):
        outcomes.append(TrialOutcome(
            objective=None if reason else _objective(spec.objective, result, mean),
            pruned=reason is not None, stop_reason=result.stop_reason, steps=result.steps,
            episodes=result.episodes, train_last100=result.last100_mean,
            train_best100=result.best100_mean, eval_mean=mean, wall_time_s=wall,
            side_by_side=side_by_side,
            checkpoints=[[steps, value] for steps, value in result.checkpoints]))  # fmt: skip
    summary = [{"seed": seed, **{key: getattr(o, key) for key in SEED_SUMMARY}}
               for seed, o in zip(spec.run_seeds, outcomes, strict=True)]  # fmt: skip

    def together(key: str) -> float | None:
        values = [getattr(o, key) for o in outcomes]
        return None if any(v is None for v in values) else score(values)

    head = TrialOutcome(
        objective=together("objective"), pruned=reason is not None,
        stop_reason=reason or results[0].stop_reason,
        steps=sum(r.steps for r in results), episodes=sum(r.episodes for r in results),
        train_last100=score([r.last100_mean for r in results]),
        train_best100=score([r.best100_mean for r in results]),
        eval_mean=together("eval_mean"), wall_time_s=wall, side_by_side=side_by_side,
        checkpoints=_checkpoints_together(results, score), seeds=summary)  # fmt: skip
    if reason is None and spec.objectives:
        head = dataclasses.replace(
            head, objectives=_objectives_together(spec, results, means, score, wall)
        )

    def fill(folder: Path) -> None:
        record = _record(spec, config)
        write_trial(folder, {**record, "seeds": list(spec.run_seeds)}, results[0],
                    evaluations[0], head.to_dict())  # fmt: skip
        for index, seed in enumerate(spec.run_seeds):
            write_trial(seed_dir(folder, index), {**record, "seed": seed, "seed_index": index},
                        results[index], evaluations[index], outcomes[index].to_dict())  # fmt: skip

    artifacts.write_dir_atomic(out_dir, fill)
    return head


# What a trial of several seeds keeps of each (``TrialOutcome.seeds``).
SEED_SUMMARY = ("objective", "eval_mean", "train_last100", "train_best100", "steps", "episodes",
                "stop_reason")  # fmt: skip


def _checkpoints_together(
    results: Sequence[RunResult], score: Callable[[Sequence[float]], float]
) -> list[list[float]]:
    """The seeds' checkpoints as their group was judged at each: the score of the
    seeds evaluated there."""
    at: dict[int, list[float]] = {}
    for result in results:
        for steps, value in result.checkpoints:
            at.setdefault(steps, []).append(value)
    return [[steps, score(values)] for steps, values in sorted(at.items())]


class ImpossibleResult(ValueError):
    """What an agent's ``train`` returned cannot be a run of its trial."""


def check_result(result: Any, spec: TrialSpec) -> None:
    """``ImpossibleResult`` unless ``result`` is a ``RunResult`` its budget allows."""
    if not isinstance(result, RunResult):
        raise ImpossibleResult(f"{spec.agent}'s train returned {type(result).__name__}, "
                               "expected an agents.RunResult")  # fmt: skip
    problem = result.problem(spec.budget)
    if problem:
        raise ImpossibleResult(f"{spec.agent}'s train returned an impossible result: {problem}")


def _measured(spec: TrialSpec, result: RunResult, eval_mean: float | None) -> dict[str, Any]:
    """What one run measures of the spec's objectives (``MEASURES``) by itself: all but
    a trial's seed_std and wall_time_s (a trial of one run, such as a re-run, has no
    seed_std: None)."""
    out: dict[str, Any] = {}
    for name in spec.objectives:
        if name in ("eval", "train_last100", "train_best100"):
            out[name] = _objective(name, result, eval_mean)
        elif name == "train_mean":  # None: no episode ended
            out[name] = float(np.mean(result.scores)) if len(result.scores) else None
        elif name == "steps_to_threshold":
            threshold = spec.env.solved_threshold
            out[name] = None if threshold is None else result.steps_to(threshold)
    return out


def _objectives_together(spec: TrialSpec, results: Sequence[RunResult],
                         means: Sequence[float | None],
                         score: Callable[[Sequence[float]], float],
                         wall: float) -> list[float | None]:  # fmt: skip
    """A trial of several seeds: each objective the ``seed_score`` of its seeds' (the
    steps to the threshold None if a seed never got there), seed_std the standard
    deviation of the seeds' scores, wall_time_s the trial's."""
    runs = [_measured(spec, result, mean) for result, mean in zip(results, means, strict=True)]
    values: list[float | None] = []
    for name in spec.objectives:
        if name == "wall_time_s":
            values.append(wall)
        elif name == "seed_std":
            scores = [_objective(spec.objective, r, m) for r, m in zip(results, means, strict=True)]
            values.append(float(np.std(scores, ddof=1)))
        else:
            each = [run[name] for run in runs]
            values.append(None if any(v is None for v in each) else float(score(each)))
    return values


def _objective(name: str, result: RunResult, eval_mean: float | None) -> float:
    value = {
        "eval": eval_mean,
        "train_last100": result.last100_mean,
        "train_best100": result.best100_mean,
    }[name]
    if value is None or not math.isfinite(value):
        raise ValueError(f"objective {name!r} is not a finite number ({value})")
    return value


def _stopped(trained: PBTResult) -> bool:
    """Whether a PBT population was stopped before its end: its reporter said stop
    (the trial was taken over by another worker, which took this one for dead),
    so its members left as pruned. A population has no pruner of its own, and
    keeps its diverged members to replace them."""
    return any(result.stop_reason in PRUNED_REASONS for result in trained.results)


def _stopped_outcome(trained: PBTResult, start: float) -> TrialOutcome:
    """What a stopped population tells: pruned, with nothing written and nothing
    deleted (its last round's checkpoint stays for the retry to go on from)."""
    return TrialOutcome(
        objective=None, pruned=True, stop_reason="pruned",
        steps=max(result.steps for result in trained.results),
        episodes=max(result.episodes for result in trained.results),
        train_last100=math.nan, eval_mean=None, wall_time_s=time.perf_counter() - start,
        side_by_side=len(trained.results),
    )  # fmt: skip


def _write_pbt_population(spec: TrialSpec, trained: PBTResult, out_dir: Path,
                      start: float) -> TrialOutcome:  # fmt: skip
    """Evaluate every member of a PBT population as a trial is evaluated; write each
    member's files under ``members/<k>/``, the lineage, and the best member's
    files as the trial's own (so that replay, plots and reports of the trial show
    its best member). The trial's objective is the best member's."""
    job = spec.pbt
    assert job is not None
    evaluations = [evaluate(r.policy, spec.env, spec.eval_episodes, spec.eval_seed)
                   for r in trained.results]  # fmt: skip
    means = [float(returns.mean()) if returns.size else None for returns in evaluations]
    objectives = [_objective(spec.objective, r, m)
                  for r, m in zip(trained.results, means, strict=True)]  # fmt: skip
    size = len(objectives)
    best = max(range(size), key=lambda k: (objectives[k], -k))
    copies = [sum(1 for e in trained.lineage if e["member"] == k and e["copied"] is not None)
              for k in range(size)]  # fmt: skip
    wall = time.perf_counter() - start
    outcomes, configs = [], []
    for k, result in enumerate(trained.results):
        configs.append(make_config(spec.agent, {**job.members[k], **trained.params[k]}))
        outcomes.append(TrialOutcome(
            objective=objectives[k], pruned=result.stop_reason in PRUNED_REASONS,
            stop_reason=result.stop_reason, steps=result.steps, episodes=result.episodes,
            train_last100=result.last100_mean, train_best100=result.best100_mean,
            eval_mean=means[k], wall_time_s=wall,
            side_by_side=size))  # fmt: skip
    summary = [{"member": k, "label": job.labels[k], "objective": outcomes[k].objective,
                "eval_mean": means[k], "train_last100": outcomes[k].train_last100,
                "start": job.params[k], "end": trained.params[k], "copies": copies[k]}
               for k in range(size)]  # fmt: skip
    head = dataclasses.replace(outcomes[best], best_member=best, members=summary,
                               schedules=schedules(job, trained, objectives))  # fmt: skip

    def member_record(k: int) -> dict[str, Any]:
        return {
            **_record(spec, configs[k]),
            "seed": job.seeds[k],
            "member": k,
            "label": job.labels[k],
            "start": job.params[k],
            "params": trained.params[k],
        }

    def fill(folder: Path) -> None:
        write_trial(
            folder,
            {**member_record(best), "label": spec.meta.get("label"), "best_member": best},
            trained.results[best],
            evaluations[best],
            head.to_dict(),
        )
        write_lineage(folder, trained.lineage)
        for k, result in enumerate(trained.results):
            write_trial(member_dir(folder, k), member_record(k), result, evaluations[k],
                        outcomes[k].to_dict())  # fmt: skip

    artifacts.write_dir_atomic(out_dir, fill)
    return head


def schedules(job: PBTSpec, trained: PBTResult, objectives: Sequence[float]) -> list[dict]:
    """Each member's schedule (``agents.pbt.member_schedule``) as plain data: its
    score, its label, the searched values of the member it goes back to (all of
    them: the network's size too), and what changed at which round."""
    size, out = len(job.members), []
    for k in range(size):
        who, params = member_schedule(trained.lineage, size, k)
        out.append({"member": k, "label": job.labels[k], "objective": objectives[k],
                    "start": dict(job.params[who]), "end": dict(trained.params[k]),
                    "changes": [[r, moved] for r, moved in schedule_changes(params)]})  # fmt: skip
    return out


def _record(spec: TrialSpec, config: Any) -> dict[str, Any]:
    """What a trial's ``config.json`` says: what it trained, with what, how long."""
    return {
        "agent": spec.agent,
        "config": config_to_dict(config),
        "seed": spec.seed,
        "eval_seed": spec.eval_seed,
        "eval_episodes": spec.eval_episodes,
        "objective": spec.objective,
        "env": spec.env.to_dict(),
        "budget": spec.budget.to_dict(),
        **({"checkpoints": spec.checkpoints.to_dict()} if spec.checkpoints else {}),
        **({"schedule": spec.schedule.to_dict()} if spec.schedule else {}),
        **spec.meta,
    }


def _write(
    out_dir: Path,
    spec: TrialSpec,
    config: Any,
    result: RunResult,
    returns: np.ndarray,
    outcome: TrialOutcome,
) -> None:
    artifacts.write_dir_atomic(out_dir, lambda folder: write_trial(
        folder, _record(spec, config), result, returns, outcome.to_dict()))  # fmt: skip
