"""The population engine: many agents trained side by side in one process, each as if alone.

A ``Population`` steps every member's environment once per tick and hands the
transitions to a *stacked learner*, which holds all members' networks,
optimizers and exploration state stacked along a leading dimension, so that
acting and learning are a few batched operations per tick, whatever the
number of members. Members join (``admit``) and leave (when their budget is
spent, a reporter stops them or they diverge) at any tick; the others go on.

What the engine keeps per member is what makes a run a run: its environment,
its observation, its step and episode counters, its budget, its reporter and
its episode log. Everything that learns is the learner's.

**The stacked-learner contract.** A learner is any object with these methods
(``StackedLearner``); ``agents.dqn.DQNLearner`` is the one shipped. Members are
integer ids the engine gives out, ascending, never reused.

- ``admit(member, config, seed)``: a new member, its weights drawn from ``seed``.
- ``release(members)``: members that left; their memory is freed.
- ``act(members, obs)``: one behaviour action per member (exploration included).
- ``observe(members, obs, actions, rewards, next_obs, terminated)``: the tick's
  transitions; the learner stores them and takes whatever learning steps are due.
- ``end_episode(member)``: the member's episode ended; returns its mean loss (NaN
  when it took no learning step).
- ``diverged(member)``: whether its learning blew up (a non-finite loss).
- optionally ``exploration(member)``: its exploration rate now (DQN's epsilon),
  for TensorBoard's ``rollout/exploration_rate``.
- ``policy(member)``: its greedy policy now, a copy; ``weights(member)``: its
  state_dict for ``weights.pt``, or None.
- ``export_member(member)`` / ``import_member(member, state)``: its complete state
  (networks, optimizer moments, counters, generator, replay memory) as plain data,
  and a member admitted with such a state, which then trains on bit for bit as
  the exported one would have.
- for population-based training (``agents.pbt``), also ``inherit(member, source,
  changes, replay)``: ``member`` takes ``source``'s whole learning state, its
  config changed by ``changes``, keeping its own generator (and its own replay
  memory when ``replay`` is "keep"); and ``member_from_plain(plain, config)``, a
  state back from its ``to_plain()`` (checkpoints on disk hold plain data only),
  checked whole, and against ``config`` when given: ValueError naming what does
  not fit, before anything the file sizes is allocated.

**Each member trains bitwise as alone.** A member's arithmetic may never depend
on who else is in the population: the learner gives each member its own
generator and memory, and its batched operations compute each member's row
exactly as they would for a population of one (``tests/test_population.py``
proves it for members admitted mid-run and for neighbours that leave).
"""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
import torch

from agents.base import (
    Budget,
    Checkpoints,
    EnvSpec,
    EpisodeLog,
    Policy,
    Reporter,
    RunResult,
    Schedule,
)
from agents.evaluation import evaluate


class StackedLearner(Protocol):
    """What the engine needs of a learner (see the module docstring)."""

    def admit(self, member: int, config: Any, seed: int) -> None: ...

    def release(self, members: np.ndarray) -> None: ...

    def act(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray: ...

    def observe(self, members: np.ndarray, obs: np.ndarray, actions: np.ndarray,
                rewards: np.ndarray, next_obs: np.ndarray,
                terminated: np.ndarray) -> None: ...  # fmt: skip

    def end_episode(self, member: int) -> float: ...

    def diverged(self, member: int) -> bool: ...

    def policy(self, member: int) -> Policy: ...

    def weights(self, member: int) -> dict[str, torch.Tensor] | None: ...

    def export_member(self, member: int) -> Any: ...

    def import_member(self, member: int, state: Any) -> None: ...


FinishCallback = Callable[[int, RunResult], None]
# A member whose env raised (in reset or step) and left: (member, the env's error).
ErrorCallback = Callable[[int, BaseException], None]


def env_fault(error: BaseException) -> bool:
    """Whether ``error``, raised inside an env's ``step`` or ``reset``, is the env's
    own: anything but a real Ctrl-C (a ``KeyboardInterrupt`` where SIGINT is not
    ignored, as it is in a sweep's worker processes)."""
    if isinstance(error, KeyboardInterrupt):
        return signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    return True


@dataclass(frozen=True, eq=False)
class CheckpointGroup:
    """Runs judged together at their checkpoints: one trial's seeds. At a checkpoint
    the engine evaluates each of them still training (they train in lockstep, so
    all reach it in one tick), then asks ``reporter.checkpoint(steps,
    score(their evaluations))`` once; True stops them all ("pruned"). A run's own
    reporter is then never asked there."""

    reporter: Reporter
    score: Callable[[Sequence[float]], float]


@dataclass
class _Member:
    """What the engine keeps of one run."""

    env: gym.Env
    budget: Budget
    log: EpisodeLog
    start: float
    checkpoints: Checkpoints | None = None
    steps: int = 0
    episode_return: float = 0.0
    evaluations: list[tuple[int, float]] = field(default_factory=list)  # at checkpoints
    schedule: list[tuple[int, int, dict[str, Any]]] = field(default_factory=list)  # still due
    next_change: int = -1  # the env step of the schedule's next round; -1: none
    group: CheckpointGroup | None = None  # judged with these others at checkpoints

    def due_checkpoint(self) -> bool:
        return self.checkpoints is not None and self.steps in self.checkpoints.steps


@dataclass
class MemberRecord:
    """A member's engine-side state at an episode boundary (``Population.record``)."""

    steps: int
    scores: list[float]
    losses: list[float] | None
    lengths: list[int]
    evaluations: list[tuple[int, float]]


class Population:
    """Members trained in lockstep: one env step of every member per tick.

    ``admit`` a member at any time (it returns the member's id) and call
    ``step()`` while ``running``; a member that stops is taken out at the end
    of that tick and its ``RunResult`` handed to ``on_finish(id, result)``, or,
    without one, kept in ``results[id]`` (a long-lived population with a
    callback keeps nothing of the members that left). ``steps[id]`` and
    ``greedy_policy(id)`` look at a member while it trains. With
    ``keep_diverged``, a member whose learning diverged trains on (PBT
    replaces it at its next round) instead of leaving.

    With ``on_error``, a member whose env raises (a plugin's env, in ``reset``
    or ``step``) leaves at that tick and ``on_error(id, error)`` is told, while
    its neighbours' tick goes on as if it had left (they train as alone);
    without one, the error is raised.
    """

    def __init__(self, learner: StackedLearner, env: EnvSpec,
                 on_finish: FinishCallback | None = None, *,
                 keep_diverged: bool = False,
                 on_error: ErrorCallback | None = None) -> None:  # fmt: skip
        self.learner, self.env, self.on_finish = learner, env, on_finish
        self.on_error = on_error
        self.keep_diverged = keep_diverged  # PBT replaces a diverged member instead
        self.exploration = getattr(learner, "exploration", None)  # an optional method
        self.members: dict[int, _Member] = {}  # the live ones, by id
        self.results: dict[int, RunResult] = {}
        self.obs: np.ndarray | None = None  # [ids given out, obs_dim]
        self.next_id = 0

    @property
    def running(self) -> bool:
        """Whether any member is still training."""
        return bool(self.members)

    def __len__(self) -> int:
        return len(self.members)

    @property
    def steps(self) -> dict[int, int]:
        return {k: m.steps for k, m in self.members.items()}

    def admit(self, config: Any, seed: int, budget: Budget, reporter: Reporter | None = None,
              checkpoints: Checkpoints | None = None, state: Any = None,
              schedule: Schedule | None = None,
              group: CheckpointGroup | None = None) -> int:  # fmt: skip
        """A new member, training from this tick on; its id.

        At each of its ``checkpoints`` its greedy policy is evaluated and the
        reporter told (``Reporter.checkpoint``), which may stop it ("pruned");
        in a ``group``, the group's reporter is told the group's score instead.
        At each round of its ``schedule`` its episode is cut, its env reset and
        its config changed (the learner's ``inherit`` of itself).
        ``state`` (from ``export_member``) makes it continue that member's
        learning instead of starting afresh; its env still starts from ``seed``."""
        if schedule is not None and schedule.rounds and not hasattr(self.learner, "inherit"):
            raise ValueError("a schedule needs a learner whose members' configs can change "
                             "(inherit)")  # fmt: skip
        # ids are the rows of obs: a member whose env fails before its row is added takes none
        env = self.env.make(checks=self.next_id == 0)  # Gymnasium's checks once (EnvSpec.make)
        first = np.asarray(env.reset(seed=int(seed))[0], dtype=np.float32)
        if self.obs is None:
            self.obs = np.zeros((0, first.size), dtype=np.float32)
        self.obs = np.concatenate([self.obs, first[None]])
        member = self.next_id
        self.next_id += 1
        if state is None:
            self.learner.admit(member, config, int(seed))
        else:
            self.learner.import_member(member, state)
        record = _Member(env, budget, EpisodeLog(reporter), time.perf_counter(), checkpoints,
                         group=group)  # fmt: skip
        if schedule is not None and schedule.rounds:
            record.schedule = list(schedule.rounds)
            record.next_change = record.schedule[0][0]
        self.members[member] = record
        return member

    def export_member(self, member: int) -> Any:
        """A live member's learning state (see ``StackedLearner``)."""
        return self.learner.export_member(member)

    def restart_episode(self, member: int, seed: int) -> None:
        """End ``member``'s episode here, as a time limit would (the return so far
        is logged as an episode; its last transition already bootstraps), and
        reset its env with ``seed``: from here on, what it sees depends on
        ``seed`` and its learning state alone, so a run restored at this point
        goes on exactly as the original (``agents.pbt``)."""
        record = self.members[member]
        if record.steps > record.log.steps_so_far:  # mid-episode
            loss = self.learner.end_episode(member)
            rate = self.exploration(member) if self.exploration else None
            record.log.end_episode(record.episode_return, record.steps, loss, rate)
            record.episode_return = 0.0
        assert self.obs is not None
        self.obs[member] = np.asarray(record.env.reset(seed=int(seed))[0], dtype=np.float32)

    def record(self, member: int) -> MemberRecord:
        """What the engine keeps of a live member between episodes, as plain data
        (with ``export_member``, all a checkpoint needs; see ``restart_episode``)."""
        record = self.members[member]
        if record.steps != record.log.steps_so_far:
            raise ValueError(f"member {member} is mid-episode: restart its episode first")
        log = record.log
        return MemberRecord(record.steps, list(log.scores), None if log.losses is None
                            else list(log.losses), list(log.lengths),
                            list(record.evaluations))  # fmt: skip

    def restore(self, member: int, record: MemberRecord, seed: int) -> None:
        """Put a record back on a member just admitted (``admit(state=...)``), its
        env reset with ``seed`` as ``restart_episode`` did when it was taken."""
        live = self.members[member]
        live.steps, live.evaluations = record.steps, [tuple(e) for e in record.evaluations]
        log = live.log
        log.scores = list(record.scores)
        log.losses = None if record.losses is None else list(record.losses)
        log.lengths.extend(record.lengths)
        log.steps_so_far = record.steps
        assert self.obs is not None
        self.obs[member] = np.asarray(live.env.reset(seed=int(seed))[0], dtype=np.float32)

    def greedy_policy(self, member: int) -> Policy:
        """A live member's greedy policy at its current weights (a copy: training goes on)."""
        return self.learner.policy(member)

    def run(self) -> dict[int, RunResult]:
        """Step until every member has left; the results kept (none with ``on_finish``)."""
        while self.running:
            self.step()
        return self.results

    def step(self) -> None:
        """One env step (and its learning) of every member."""
        # The per-member loops run on plain Python values: numpy's scalar indexing
        # costs more than the bookkeeping it serves.
        ids = list(self.members)
        live = np.array(ids, dtype=np.int64)
        assert self.obs is not None
        obs = self.obs[live]  # a copy (fancy indexing)
        actions = self.learner.act(live, obs)
        observations, rewards, terminated, ended, resets = [], [], [], [], {}
        broken: dict[int, BaseException] = {}  # member -> its env's error (``on_error``)
        for k, action in zip(ids, actions.tolist(), strict=True):
            env = self.members[k].env
            try:
                observation, reward, term, trunc, _ = env.step(action)
                if term or trunc:  # copied first: an env may reuse its buffer for reset's
                    observation = np.array(observation, dtype=np.float32)
                    resets[len(observations)] = env.reset()[0]
            except BaseException as error:  # an env's sys.exit or KeyboardInterrupt too
                if self.on_error is None or not env_fault(error):
                    raise
                broken[k] = error
                continue
            observations.append(observation)
            rewards.append(reward)
            terminated.append(term)
            ended.append(bool(term or trunc))
        if broken:  # the others' tick goes on as if these had left before it
            kept = [row for row, k in enumerate(ids) if k not in broken]
            ids, live, obs, actions = [ids[r] for r in kept], live[kept], obs[kept], actions[kept]
            self._leave_broken(broken)
            if not ids:
                return
        next_obs = np.array(observations, dtype=np.float32)
        stored_rewards = np.array(rewards, dtype=np.float32)
        self.learner.observe(live, obs, actions, stored_rewards, next_obs,
                             np.array(terminated, dtype=np.float32))  # fmt: skip
        for row, observation in resets.items():
            next_obs[row] = observation
        self.obs[live] = next_obs

        finished = []
        judged: dict[CheckpointGroup, list[int]] = {}  # groups at a checkpoint this tick
        # an episode's return sums the rewards as stored (float32), as the learner saw them
        for k, reward, episode_ended in zip(ids, stored_rewards.tolist(), ended, strict=True):
            member = self.members[k]
            member.steps += 1
            member.episode_return += reward
            if episode_ended:
                loss = self.learner.end_episode(k)
                rate = self.exploration(k) if self.exploration else None
                member.log.end_episode(member.episode_return, member.steps, loss, rate)
                member.episode_return = 0.0
            reason = self._stop_reason(k, member, episode_ended, judged)
            if reason is not None:
                finished.append((k, reason))
            elif member.steps == member.next_change:
                self._change(k, member)
        for group, members in judged.items():
            if self._judge(group, members):
                finished.extend((k, "pruned") for k in members)
        if finished:
            self._finish(finished)

    def _leave_broken(self, broken: dict[int, BaseException]) -> None:
        """Take out the members whose env raised, and tell ``on_error``."""
        assert self.on_error is not None
        for k in broken:
            with contextlib.suppress(Exception):  # a broken env may not close either
                self.members[k].env.close()
            del self.members[k]
        self.learner.release(np.array(list(broken), dtype=np.int64))
        for k, error in broken.items():
            self.on_error(k, error)

    def _stop_reason(self, k: int, member: _Member, ended: bool,
                     judged: dict[CheckpointGroup, list[int]]) -> str | None:  # fmt: skip
        """Why member ``k`` stops after this tick's step, or None. A member of a
        group due at a checkpoint is evaluated and put in ``judged``: its group is
        judged once all its members have stepped (``_judge``)."""
        if not self.keep_diverged and self.learner.diverged(k):
            return "diverged"
        reason = member.log.after_step(member.budget, member.steps, ended)
        if reason is None and member.due_checkpoint():
            if member.group is not None:
                self._evaluate(k, member)
                judged.setdefault(member.group, []).append(k)
            elif self._checkpoint(k, member):
                return "pruned"
        return reason

    def _change(self, k: int, member: _Member) -> None:
        """A member's schedule's round: its episode cut, its env reset, its config
        changed, as ``agents.pbt.train_pbt`` does at a round (``restart_episode``,
        then ``inherit``)."""
        _, seed, changes = member.schedule.pop(0)
        member.next_change = member.schedule[0][0] if member.schedule else -1
        self.restart_episode(k, seed)
        if changes:
            self.learner.inherit(k, k, dict(changes), "keep")  # type: ignore[attr-defined]

    def _evaluate(self, k: int, member: _Member) -> float:
        """A member's greedy evaluation at a checkpoint, recorded."""
        assert member.checkpoints is not None
        plan = member.checkpoints
        score = float(evaluate(self.learner.policy(k), self.env, plan.episodes, plan.seed).mean())
        member.evaluations.append((member.steps, score))
        return score

    def _checkpoint(self, k: int, member: _Member) -> bool:
        """Evaluate a member at a checkpoint; whether its reporter stops it."""
        score = self._evaluate(k, member)
        stop = getattr(member.log.reporter, "checkpoint", None)
        return bool(stop(member.steps, score)) if stop is not None else False

    def _judge(self, group: CheckpointGroup, members: list[int]) -> bool:
        """Whether a group's reporter stops the group's ``members``, just evaluated
        at one checkpoint, on their score together."""
        steps = self.members[members[0]].steps
        scores = [self.members[k].evaluations[-1][1] for k in members]
        stop = getattr(group.reporter, "checkpoint", None)
        return bool(stop(steps, float(group.score(scores)))) if stop is not None else False

    def _finish(self, finished: Sequence[tuple[int, str]]) -> None:
        """Take finished members out: their results (handed on while the learner still
        holds them, so that what ``on_finish`` does, such as a final evaluation,
        runs in the learner's arithmetic mode), then free their places."""
        done = []
        for k, reason in finished:
            member = self.members.pop(k)
            result = member.log.result(
                member.steps, reason, member.start, self.learner.policy(k), self.learner.weights(k)
            )
            result.checkpoints = member.evaluations
            done.append((k, result))
            member.env.close()
        try:
            for k, result in done:
                if self.on_finish is not None:
                    self.on_finish(k, result)
                else:
                    self.results[k] = result
        finally:
            self.learner.release(np.array([k for k, _ in finished], dtype=np.int64))


def train_together(
    learner: StackedLearner,
    configs: Sequence[Any],
    seeds: Sequence[int],
    env: EnvSpec,
    budget: Budget,
    reporters: Sequence[Reporter | None] | None = None,
    on_finish: FinishCallback | None = None,
) -> list[RunResult]:
    """Train these runs as one population from the first tick; results in order."""
    if len(configs) != len(seeds) or not configs:
        raise ValueError("need one seed per config and at least one config")
    results: dict[int, RunResult] = {}

    def finished(k: int, result: RunResult) -> None:
        results[k] = result
        if on_finish is not None:
            on_finish(k, result)

    population = Population(learner, env, finished)
    for config, seed, reporter in zip(configs, seeds, reporters or [None] * len(configs),
                                      strict=True):  # fmt: skip
        population.admit(config, seed, budget, reporter)
    population.run()
    return [results[k] for k in range(len(configs))]
