"""A worker process: claim a trial, run it, tell the study; until no work is left.

Local workers (started by the driver) and workers on other machines run this
same loop against the same study. Claiming is serialised by a lock so that a
sweep ends with exactly its planned number of trials: a worker may only create
a new trial while fewer than planned are pending, running or finished, and a
queued trial (a retry, a leaderboard re-run) is always taken first.
"""

from __future__ import annotations

import functools
import math
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import torch
from optuna.trial import FrozenTrial, TrialState

from agents.replay import replay_bytes
from sweeper import seeding
from sweeper.artifacts import trial_dir
from sweeper.locks import sweep_lock
from sweeper.space import SearchSpace
from sweeper.study import RERUNS, SEARCH, make_pruner, make_sampler, open_storage, study_name
from sweeper.trial import TrialOutcome, TrialSpec, run_trials

REPORT_EVERY = 10  # episodes between intermediate values sent to the study
# Replay memory one worker's population may take; a batch stops growing there.
DEFAULT_POPULATION_MEMORY = 4 * 2**30


@dataclass(frozen=True)
class Phase:
    """One study of a sweep: the search itself, or the leaderboard re-runs."""

    kind: str  # SEARCH or RERUNS
    space: SearchSpace
    sweep_dir: Path
    storage_url: str | None = None

    @property
    def study_name(self) -> str:
        return study_name(self.space.name, self.kind)

    @property
    def planned_new(self) -> int:
        """Trials a worker may create; re-runs are all queued up front, so none."""
        return self.space.trials if self.kind == SEARCH else 0

    def sampler(self, slot: int) -> optuna.samplers.BaseSampler:
        """The sampler for the trial in planned slot ``slot`` (see ``claim``).

        Random and TPE samplers are seeded from (sweep seed, slot), so a
        trial's draw does not depend on which worker asked first. The grid
        sampler takes the sweep seed itself: it shuffles the grid once with it
        and hands out its points in that order, so every claim must see the
        same shuffle."""
        if self.kind == RERUNS:
            return quiet_sampler()  # never samples: every re-run is queued
        if self.space.sampler == "grid":
            return make_sampler("grid", self.space.seed, self.space.grid())
        return make_sampler(self.space.sampler, seeding.sampler_seed(self.space.seed, slot))

    @functools.cached_property
    def obs_dim(self) -> int:
        env = self.space.env.make()
        dim = int(np.prod(env.observation_space.shape or (1,)))
        env.close()
        return dim

    def replay_memory(self, spec: TrialSpec) -> int:
        """Replay memory a trial's agent will allocate (0 for agents without replay)."""
        capacity = spec.values.get("buffer_size")
        return 0 if capacity is None else replay_bytes([int(capacity)], self.obs_dim)

    def open_study(self) -> optuna.Study:
        storage = open_storage(self.storage_url, self.sweep_dir)
        return optuna.load_study(
            study_name=self.study_name,
            storage=storage,
            sampler=quiet_sampler(),
            pruner=make_pruner(self.space.pruner),
        )

    def trial_spec(self, trial: optuna.Trial, slot: int | None) -> TrialSpec:
        """Ask the trial for its parameters and record its slot, seed and label.

        A queued trial (a retry, a re-run) brings them in its user attrs
        (re-runs have no slot: their seed and label were set when queued)."""
        space = self.space
        params = space.suggest(trial)
        attrs = trial.user_attrs
        slot = attrs.get("slot", slot)
        seed = attrs["seed"] if "seed" in attrs else seeding.trial_seed(space.seed, slot)
        label = attrs["label"] if "label" in attrs else space.label(slot, params)
        for key, value in (("slot", slot), ("seed", seed), ("label", label), ("claimed", True)):
            if value is not None:
                trial.set_user_attr(key, value)  # "claimed" last: the claim is complete
        eval_seed = (
            seeding.search_eval_seed(space.seed)
            if self.kind == SEARCH
            else seeding.rerun_eval_seed(space.seed, attrs["run"])
        )
        agent, values, budget = space.setup(params)
        return TrialSpec(
            agent=agent,
            values=values,
            env=space.env,
            budget=budget,
            seed=seed,
            eval_seed=eval_seed,
            eval_episodes=space.eval_episodes,
            objective=space.objective,
            meta={
                "trial": trial.number,
                "slot": slot,
                "label": label,
                "params": params,
                "phase": self.kind,
            },
        )


@dataclass(frozen=True)
class WorkerJob:
    """What one worker process does: trials of ``phase``, up to ``population`` at once.

    ``quota`` is this worker's even share of the phase's work (the driver
    splits it among its workers), so that with equal budgets every worker
    ends at about the same time; once it is used up, the worker still takes
    whatever is left unclaimed. None (a worker joining on its own): no quota.
    """

    phase: Phase
    device: str = "cpu"
    worker: int = 0
    population: int = 1
    quota: int | None = None
    memory_limit: int = DEFAULT_POPULATION_MEMORY


class OptunaReporter:
    """The agent-facing reporter of one trial: intermediate values and pruning."""

    def __init__(self, trial: optuna.Trial, every: int = REPORT_EVERY) -> None:
        self.trial = trial
        self.every = every
        self.pending = False

    def report(self, value: float, step: int) -> None:
        if step % self.every == 0 and math.isfinite(value):
            self.trial.report(value, step)
            self.pending = True

    def should_stop(self) -> bool:
        if not self.pending:
            return False
        self.pending = False
        return self.trial.should_prune()


def counts_towards_plan(trial: FrozenTrial) -> bool:
    """Whether a trial takes one of the planned slots. A failed trial that gave
    its slot away (to its retry, or because it died while being claimed)
    does not."""
    if trial.state == TrialState.FAIL:
        return trial.user_attrs.get("counted", True)
    return True


Claim = tuple[optuna.Trial, TrialSpec]


def claim_batch(study: optuna.Study, phase: Phase, size: int, quota: int | None = None,
                memory_limit: int | None = None) -> list[Claim]:  # fmt: skip
    """Up to ``size`` trials to run together, or [] when the phase has no work left.

    Every planned trial owns a *slot* 0..N-1: a new trial takes the next free
    one, a retry keeps its original's. Seeds and labels ("exp 13 trial 10")
    come from the slot, not from Optuna's trial number, which retries advance.
    Queued trials (retries, re-runs) come first; a retry is always claimed on
    its own, so a trial that failed cannot take a population down with it.
    At most ``quota`` trials are claimed while a quota is left (see
    ``WorkerJob``); ``memory_limit`` bounds the replay memory of the batch.
    At least one trial is claimed while any work is left.
    """
    claims: list[Claim] = []
    memory = 0
    with sweep_lock(phase.sweep_dir):
        trials = study.get_trials(deepcopy=False)
        waiting = [t for t in trials if t.state == TrialState.WAITING]  # asked in this order
        taken = sum(1 for t in trials if counts_towards_plan(t))
        left = len(waiting) + max(0, phase.planned_new - taken)
        if left == 0:
            return []
        size = max(1, min(size, left, quota or left))
        while len(claims) < size:
            slot: int | None = None
            if waiting:
                retry = "retry_of" in waiting[0].user_attrs
                if retry and claims:
                    break  # the retry goes alone, next time
                waiting.pop(0)
            elif taken < phase.planned_new:
                retry, slot, taken = False, taken, taken + 1
            else:
                break
            claims.append(_claim_one(study, phase, slot))
            memory += phase.replay_memory(claims[-1][1])
            if retry or (memory_limit is not None and memory >= memory_limit):
                break
    return claims


def _claim_one(study: optuna.Study, phase: Phase, slot: int | None) -> Claim:
    """Ask for one trial (the first queued one, if any) and draw its parameters.
    ``slot`` is None for a queued trial, which carries its own."""
    study.sampler = phase.sampler(slot or 0)
    try:
        trial = study.ask()
        # Parameters are drawn inside the lock: TPE's constant liar must see them.
        return trial, phase.trial_spec(trial, slot=slot)
    finally:
        study.sampler = quiet_sampler()


def quiet_sampler() -> optuna.samplers.BaseSampler:
    """The sampler a study holds between claims, when trials are told.

    ``GridSampler.after_trial`` calls ``study.stop()`` once the grid is used up,
    which raises outside ``study.optimize``; none of our samplers needs its
    ``after_trial`` hook, so tells go through a sampler that does nothing there."""
    return optuna.samplers.RandomSampler(seed=0)


def fail_and_retry(study: optuna.Study, trial: FrozenTrial | optuna.Trial, reason: str) -> bool:
    """Mark a trial FAIL with ``reason`` and queue it again if it deserves it.

    A trial that failed once is retried once, with the same parameters, seed
    and slot; a retry that fails stays failed and keeps its slot. A trial that
    died while being claimed (before "claimed" was recorded) never ran: a
    queued one goes back in the queue as it was, a fresh one frees its slot.
    Call under the sweep lock. Returns whether something was queued."""
    live = trial if isinstance(trial, optuna.Trial) else optuna.Trial(study, trial._trial_id)
    attrs = dict(trial.user_attrs)
    live.set_user_attr("error", reason[-2000:])
    if not attrs.get("claimed"):
        fixed = trial.system_attrs.get("fixed_params")
        if fixed is not None:
            study.enqueue_trial(fixed, user_attrs=attrs)
        live.set_user_attr("counted", False)
        study.tell(trial.number, state=TrialState.FAIL)
        return fixed is not None
    if "retry_of" in attrs:
        study.tell(trial.number, state=TrialState.FAIL)
        return False
    carried = {
        k: v
        for k, v in attrs.items()
        if k in ("slot", "seed", "label", "source_trial", "rank", "run")
    }
    live.set_user_attr("counted", False)
    study.enqueue_trial(trial.params, user_attrs={**carried, "retry_of": trial.number})
    study.tell(trial.number, state=TrialState.FAIL)
    return True


def run_worker(job: WorkerJob) -> int:
    """Run trials of ``job.phase`` until none are left; returns how many this worker ran."""
    torch.set_num_threads(1)
    phase = job.phase
    study = phase.open_study()
    done = 0
    while claims := claim_batch(
        study, phase, job.population, quota_left(job.quota, done), job.memory_limit
    ):
        run_claims(study, claims, phase, job.device)
        done += len(claims)
    return done


def quota_left(quota: int | None, done: int) -> int | None:
    """What is left of a worker's quota; None once it is used up (or without one)."""
    if quota is None or done >= quota:
        return None
    return quota - done


def run_claims(study: optuna.Study, claims: list[Claim], phase: Phase, device: str) -> None:
    """Train claimed trials together; tell each result the moment its agent finishes."""
    trials = [trial for trial, _ in claims]
    specs = [spec for _, spec in claims]
    told = [False] * len(claims)

    def done(k: int, outcome: TrialOutcome) -> None:
        trial = trials[k]
        for key in ("stop_reason", "steps", "episodes", "train_last100", "eval_mean",
                    "wall_time_s", "population"):  # fmt: skip
            value: Any = getattr(outcome, key)
            trial.set_user_attr(key, value)
        if outcome.pruned:
            study.tell(trial, state=TrialState.PRUNED)
        else:
            study.tell(trial, outcome.objective)
        told[k] = True
        print(progress_line(study, phase, trial.number, specs[k], outcome), flush=True)

    out_dirs = [trial_dir(phase.sweep_dir, phase.kind, t.number) for t in trials]
    # Trials train together only with the same agent and budget (a comparison mixes them).
    groups: dict[tuple, list[int]] = {}
    for k, spec in enumerate(specs):
        groups.setdefault((spec.agent, repr(spec.budget)), []).append(k)
    for members in groups.values():
        run_group(study, phase, device, members, trials, specs, out_dirs, told, done)


def run_group(study, phase, device, members, trials, specs, out_dirs, told, done) -> None:
    def done_member(k: int, outcome: TrialOutcome) -> None:
        done(members[k], outcome)

    try:
        run_trials([specs[k] for k in members], [out_dirs[k] for k in members],
                   [OptunaReporter(trials[k]) for k in members], device,
                   on_done=done_member)  # fmt: skip
    except Exception as error:
        reason = "".join(traceback.format_exception_only(error)).strip()
        with sweep_lock(phase.sweep_dir):
            for k in members:
                trial = trials[k]
                if told[k]:
                    continue
                retried = fail_and_retry(study, trial, traceback.format_exc())
                print(f"[{phase.study_name}] {specs[k].meta['label']} (#{trial.number}) "
                      f"failed: {reason}" + ("; queued for one retry" if retried else ""),
                      flush=True)  # fmt: skip


def progress_line(
    study: optuna.Study, phase: Phase, number: int, spec: TrialSpec, outcome: TrialOutcome
) -> str:
    """One line per finished trial: progress, this trial's score, the best so far."""
    trials = study.get_trials(deepcopy=False)
    finished = sum(1 for t in trials if t.state.is_finished() and counts_towards_plan(t))
    planned = phase.planned_new or sum(1 for t in trials if counts_towards_plan(t))
    result = f"pruned ({outcome.stop_reason})" if outcome.pruned else f"{outcome.objective:.2f}"
    line = (
        f"[{phase.study_name}] {finished}/{planned} | {spec.meta['label']} (#{number}): "
        f"{result} | {outcome.steps} steps, {outcome.episodes} episodes, "
        f"{outcome.wall_time_s:.0f} s"
    )
    if phase.kind == SEARCH:
        complete = [t for t in trials if t.state == TrialState.COMPLETE and t.value is not None]
        best = max(complete, key=lambda t: t.value, default=None)
        if best is not None:
            line += f" | best {best.value:.2f} ({best.user_attrs.get('label')})"
    return line
