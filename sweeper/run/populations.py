"""A PBT population trained as one trial of a sweep (``sampler: pbt``).

The phase gives the trial its ``PopulationSpec`` (``sweeper.run.phases``):
each member's starting config and seed, and the plan. The population trains
with ``agents.pbt.train_pbt``; at every round its checkpoint is written
atomically to ``populations/<slot>.pt``, so a trial that is interrupted
(Ctrl-C, a full disk) or whose worker died goes on from its last round when
it is claimed again, and ends as the uninterrupted run would have. A damaged
checkpoint is set aside with a warning and the population starts again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents import Reporter, get_agent, make_config
from agents.base import Budget, EnvSpec
from agents.pbt import PBTCheckpoint, PBTPlan, PBTResult, train_pbt
from agents.schema import clip
from sweeper.results import artifacts


@dataclass(frozen=True)
class PopulationSpec:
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


def train_population(agent: str, env: EnvSpec, budget: Budget, job: PopulationSpec,
                     reporter: Reporter | None = None, label: str = "") -> PBTResult:  # fmt: skip
    """Train the population, from its last round's checkpoint if there is one."""
    configs = [make_config(agent, values) for values in job.members]
    recent: dict[int, float] = {}
    reporters = [MemberReporter(reporter, recent, k) for k in range(len(configs))]

    def save(checkpoint: PBTCheckpoint) -> None:
        artifacts.write_file_atomic(job.checkpoint, artifacts.torch_bytes(checkpoint.to_plain()))

    make_learner = get_agent(agent).learner
    assert make_learner is not None  # the space checked it
    learner = make_learner(env)
    resume = read_checkpoint(job.checkpoint, learner, len(configs))
    if resume is not None:
        steps = resume.round * job.plan.interval
        print(f"{label or 'population'}: goes on from round {resume.round} ({steps:,} env "
              f"steps of each member), {job.checkpoint.name}", flush=True)  # fmt: skip
    return train_pbt(learner, configs, job.seeds, env, budget, job.plan, reporters, save, resume)


def read_checkpoint(path: Path, learner: Any, members: int) -> PBTCheckpoint | None:
    """The population's last round, or None: none yet, or damaged (set aside, with
    a warning: the population starts again rather than fail). Every member's
    state is read back by ``learner`` once here, so a damaged one is found now."""
    if not path.exists():
        return None
    try:
        checkpoint = PBTCheckpoint.from_plain(artifacts.load_plain(path, "a PBT checkpoint"))
        if len(checkpoint.learners) != members:
            raise artifacts.DamagedFile(path, f"{len(checkpoint.learners)} members, "
                                        f"expected {members}")  # fmt: skip
        for state in checkpoint.learners:
            learner.member_from_plain(state)
        return checkpoint
    except (artifacts.DamagedFile, KeyError, TypeError, ValueError, AttributeError) as error:
        aside = path.with_name(path.name + ".damaged")
        path.replace(aside)
        problem = error.problem if isinstance(error, artifacts.DamagedFile) else repr(error)
        print(
            f"warning: {path}: not a PBT checkpoint ({clip(problem)}); set "
            f"aside as {aside.name}, the population starts again from step 0",
            flush=True,
        )
        return None
