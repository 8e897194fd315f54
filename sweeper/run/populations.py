"""A PBT population trained as one trial of a sweep (``sampler: pbt``).

The phase gives the trial its ``PBTSpec`` (``sweeper.run.phases``):
each member's starting config and seed, and the plan. The population trains
with ``agents.pbt.train_pbt``; at every round its checkpoint is written
atomically to ``populations/<slot>.pt``, so a trial that is interrupted
(Ctrl-C, a full disk) or whose worker died goes on from its last round when
it is claimed again, and ends as the uninterrupted run would have. The
checkpoint names the population it was written for (``identity``); one that
is damaged, another population's, not what the plan and budget could have
written, or a symlink is set aside with a one-line warning and the population
starts again (``read_checkpoint``), rather than fail or train on from it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agents import Reporter, get_agent, make_config
from agents.base import Budget, EnvSpec
from agents.pbt import PBTCheckpoint, PBTPlan, PBTResult, train_pbt
from agents.validation import clip
from sweeper.results import artifacts


@dataclass(frozen=True)
class PBTSpec:
    """A PBT population: its plan and, for each member, the config values and
    searched values it starts from, its seed and label."""

    plan: PBTPlan
    members: tuple[dict[str, Any], ...]
    seeds: tuple[int, ...]
    params: tuple[dict[str, Any], ...]
    labels: tuple[str, ...]
    checkpoint: Path  # its last round, kept while it trains


class MemberReporter:
    """A member's reporter: its progress goes to the trial's reporter as the best
    recent mean of the population (once a round of episodes of member 0), and
    the trial's reporter says when to stop (Ctrl-C). Members have no TensorBoard
    run of their own."""

    def __init__(self, trial: Reporter | None, recent: dict[int, float], member: int) -> None:
        self.trial, self.recent, self.member = trial, recent, member

    def report(self, value: float, episodes: int, steps: int) -> None:
        self.recent[self.member] = value
        if self.member == 0 and self.trial is not None:
            self.trial.report(max(self.recent.values()), episodes, steps)

    def should_stop(self) -> bool:
        return self.trial is not None and self.trial.should_stop()


def train_pbt_population(agent: str, env: EnvSpec, budget: Budget, job: PBTSpec,
                     reporter: Reporter | None = None, label: str = "") -> PBTResult:  # fmt: skip
    """Train the population, from its last round's checkpoint if there is one it
    can go on from (``read_checkpoint``); every round's checkpoint is written with
    the population's ``identity``."""
    configs = [make_config(agent, values) for values in job.members]
    recent: dict[int, float] = {}
    reporters = [MemberReporter(reporter, recent, k) for k in range(len(configs))]

    owner = identity(agent, env, budget, job)

    def save(checkpoint: PBTCheckpoint) -> None:
        plain = {IDENTITY: owner, **checkpoint.to_plain()}
        artifacts.write_file_atomic(job.checkpoint, artifacts.torch_bytes(plain))

    make_learner = get_agent(agent).learner
    assert make_learner is not None  # the space checked it
    resume = read_checkpoint(job.checkpoint, owner, lambda: make_learner(env), configs,
                             job.plan, budget)  # fmt: skip
    learner = make_learner(env)
    if resume is not None:
        steps = resume.round * job.plan.interval
        print(f"{label or 'population'}: goes on from round {resume.round} ({steps:,} env "
              f"steps of each member), {job.checkpoint.name}", flush=True)  # fmt: skip
    return train_pbt(learner, configs, job.seeds, env, budget, job.plan, reporters, save, resume)


# The key of a round checkpoint that says which population it was written for.
IDENTITY = "identity"
# How reading plain data that is not what it should be fails (torch's shape errors
# are RuntimeErrors, a number too large for numpy an OverflowError). Not MemoryError:
# a learner checks every size in a state before it allocates it, so running out of
# memory is the machine's, and must not set a good checkpoint aside.
UNREADABLE = (ValueError, KeyError, TypeError, AttributeError, IndexError, RuntimeError,
              OverflowError)  # fmt: skip


def identity(agent: str, env: EnvSpec, budget: Budget, job: PBTSpec) -> str:
    """Which population a round checkpoint belongs to, as a digest: the agent, env
    and budget, the plan (its seed is the slot's) and each member's starting
    config, seed and label (its slot). Another sweep's, slot's or plan's differs."""
    what = {"agent": agent, "env": env.to_dict(), "budget": budget.to_dict(),
            "plan": dataclasses.asdict(job.plan), "members": job.members, "seeds": job.seeds,
            "labels": job.labels}  # fmt: skip
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=repr).encode()).hexdigest()


def read_checkpoint(path: Path, owner: str, make_learner: Callable[[], Any],
                    configs: Sequence[Any], plan: PBTPlan,
                    budget: Budget) -> PBTCheckpoint | None:  # fmt: skip
    """The population's last round, or None: none yet, or one it cannot go on
    from, set aside with a one-line warning (the population starts again rather
    than fail): a symlink (never followed), a damaged file, another population's
    (its identity is not ``owner``), one that ``PBTCheckpoint.check`` refuses for
    ``configs``, ``plan`` and ``budget``, or one with a member's state that a
    learner of ``make_learner`` does not take as a member training with the
    config it has at that round (``PBTCheckpoint.member_configs``; each is put in
    one once here, so that a damaged one is found now, not when training goes
    on)."""
    if path.is_symlink():
        return _set_aside(path, "symlink", f"a symlink (to {os.readlink(path)}), not a PBT "
                                           "checkpoint; not followed")  # fmt: skip
    if not path.exists():
        return None
    try:
        plain = artifacts.load_plain(path, "a PBT checkpoint")
        if not isinstance(plain, dict) or not isinstance(plain.get(IDENTITY), str):
            raise ValueError("it does not say which population it belongs to")
        if plain[IDENTITY] != owner:
            return _set_aside(path, "foreign", "another population's checkpoint (written for "
                                               "another sweep, slot or plan)")  # fmt: skip
        checkpoint = PBTCheckpoint.from_plain(plain)
        checkpoint.check(configs, plan, budget)
        probe, now = make_learner(), checkpoint.member_configs(configs, plan)
        for k, state in enumerate(checkpoint.learners):
            try:
                probe.import_member(k, probe.member_from_plain(state, now[k]))
            except UNREADABLE as error:
                raise ValueError(f"learners[{k}]: {error or repr(error)}") from None
            probe.release(np.array([k], dtype=np.int64))
        return checkpoint
    except UNREADABLE as error:
        problem = error.problem if isinstance(error, artifacts.DamagedFile) else str(error)
        return _set_aside(path, "damaged", f"not a PBT checkpoint ({clip(problem or repr(error))})")


def _set_aside(path: Path, tag: str, problem: str) -> None:
    aside = artifacts.set_aside(path, tag)
    print(f"warning: {path}: {problem}; set aside as {aside.name}, the population starts "
          "again from step 0", flush=True)  # fmt: skip
