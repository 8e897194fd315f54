"""The two studies of a sweep, as the workers see them: how a trial gets its
sampler, parameters, seed and label."""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import optuna

from agents import Budget, get_agent, make_config
from agents.base import Checkpoints, trial_memory
from agents.pbt import replay_schedule
from sweeper.results.layout import population_checkpoint
from sweeper.results.locks import sweep_lock
from sweeper.results.study import (
    RERUNS,
    SEARCH,
    make_pruner,
    make_sampler,
    open_storage,
    point_sampler,
    study_name,
)
from sweeper.run.populations import PBTSpec
from sweeper.run.trial import TrialSpec
from sweeper.space import Space, seeding


@dataclass(frozen=True)
class Phase:
    """One study of a sweep: the search itself, or the leaderboard re-runs."""

    kind: str  # SEARCH or RERUNS
    space: Space
    sweep_dir: Path
    storage_url: str | None = None

    @property
    def study_name(self) -> str:
        return study_name(self.space.name, self.kind)

    def lock(self):
        """The sweep-wide claim lock (an advisory lock on PostgreSQL, else a file lock)."""
        return sweep_lock(self.sweep_dir, self.storage_url, self.space.name)

    @property
    def planned_new(self) -> int:
        """Trials a worker may create; re-runs are all queued up front, so none."""
        return self.space.trials if self.kind == SEARCH else 0

    def sampler(self, slot: int) -> optuna.samplers.BaseSampler:
        """The sampler for the trial in planned slot ``slot`` (see ``claim``).

        Random, TPE, CMA-ES and GP samplers are seeded from (sweep seed, slot),
        so a trial's draw does not depend on which worker asked first. The grid
        sampler takes the sweep seed itself: it shuffles the grid once with it
        and hands out its points in that order, so every claim must see the
        same shuffle; so does QMC, whose sequence is scrambled once with it (its
        place in the sequence is a count the study keeps)."""
        if self.kind == RERUNS or self.space.sampler == "pbt":
            # re-runs are all queued; a population draws its members itself
            return quiet_sampler()
        space = self.space
        if space.points:  # slot k trains points[k], as listed
            return point_sampler(space.points[slot])
        if space.sampler == "grid":
            return make_sampler("grid", space.seed, space.grid())
        # qmc: one sequence for the sweep, scrambled once
        seed = space.seed if space.sampler == "qmc" else seeding.sampler_seed(space.seed, slot)
        sampler = make_sampler(space.sampler, seed, settings=space.sampler_settings,
                               objectives=space.objectives)  # fmt: skip
        if slot < len(space.enqueue):  # a warm start: its values, the sampler's for the rest
            return point_sampler(space.enqueue[slot], sampler)
        return sampler

    @functools.cached_property
    def dims(self) -> tuple[int, int]:
        return self.space.env.dims()

    def memory(self, spec: TrialSpec) -> int:
        """Bytes a trial's agent will allocate, by the agent's own account of its
        config (``memory_parts``), its defaults included; 0 for agents that declare
        none. A PBT population: all its members, twice (a round's checkpoint
        copies them); a trial of several seeds: each of them."""
        members = spec.pbt.members if spec.pbt else (spec.values,)
        total = sum(sum(trial_memory(make_config(spec.agent, values), *self.dims).values())
                    for values in members)  # fmt: skip
        return total * (2 if spec.pbt else len(spec.run_seeds))

    @property
    def seeds_per_trial(self) -> int:
        """The seeds each of the phase's trials trains (the search's
        ``seeds_per_trial``; a re-run is one seed)."""
        return self.space.seeds_per_trial if self.kind == SEARCH else 1

    def open_study(self) -> optuna.Study:
        """The phase's study, opened once in this process and then reused.

        A journal storage replays the whole file when it is opened, and then
        reads only what was appended since: opened at each call (the driver's
        run record asked twice a beat), a 400-trial journal cost its whole
        replay every time (bench/storage_open.py). Not carried to the workers:
        each process opens its own (``__getstate__``)."""
        study = self.__dict__.get("_study")
        if study is None:
            study = optuna.load_study(
                study_name=self.study_name,
                storage=open_storage(self.storage_url, self.sweep_dir),
                sampler=quiet_sampler(),
                pruner=make_pruner(self.space.pruner),
            )
            object.__setattr__(self, "_study", study)
        return study

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_study"}

    def trial_spec(self, trial: optuna.Trial, slot: int | None) -> TrialSpec:
        """Ask the trial for its parameters and record its slot, seed and label.

        A queued trial (a retry, a re-run) brings them in its user attrs
        (re-runs have no slot: their seed and label were set when queued)."""
        space = self.space
        params = {} if self.population_based else space.suggest(trial)
        attrs = trial.user_attrs
        slot = attrs.get("slot", slot)
        seed = attrs["seed"] if "seed" in attrs else seeding.trial_seed(space.seed, slot)
        seeds = (seeding.trial_seeds(space.seed, slot, self.seeds_per_trial)
                 if self.seeds_per_trial > 1 else ())  # fmt: skip
        label = attrs["label"] if "label" in attrs else space.label(slot, params)
        for key, value in (("slot", slot), ("seed", seed), ("label", label), ("claimed", True)):
            if value is not None:
                trial.set_user_attr(key, value)  # "claimed" last: the claim is complete
        eval_seed = (
            seeding.search_eval_seed(space.seed)
            if self.kind == SEARCH
            else seeding.rerun_eval_seed(space.seed, attrs["run"])
        )
        plan = attrs.get("schedule")  # a PBT member's, replayed: from its start
        agent, values, budget = space.setup(plan["start"] if plan else params)
        pbt = self.pbt_population(slot) if self.population_based else None
        schedule = (replay_schedule(plan["changes"], plan["interval"], budget, seed)
                    if plan else None)  # fmt: skip
        return TrialSpec(
            pbt=pbt,
            schedule=schedule,
            checkpoints=self.checkpoints(agent, budget),
            agent=agent,
            values=values,
            env=space.env,
            budget=budget,
            seed=seed,
            seeds=seeds,
            seed_score=space.seed_score,
            eval_seed=eval_seed,
            eval_episodes=space.eval_episodes,
            objective=space.objective,
            objectives=tuple(name for name, _ in space.objectives),
            meta={
                "trial": trial.number,
                "slot": slot,
                "label": label,
                "params": params,
                "phase": self.kind,
                **({"replays": attrs["search_label"]} if plan else {}),
            },
        )

    @property
    def population_based(self) -> bool:
        return self.kind == SEARCH and self.space.pbt is not None

    def pbt_population(self, slot: int) -> PBTSpec:
        """The PBT population in search slot ``slot``: members ``slot x size`` to
        ``slot x size + size - 1`` of the sweep, each drawn, seeded and labelled as
        the random sampler's trial of that slot would be (so a random search of
        the same space and seed starts from the same configurations)."""
        space = self.space
        assert space.pbt is not None
        size = space.pbt.population
        members = range(slot * size, (slot + 1) * size)
        params = [draw(space, seeding.sampler_seed(space.seed, m)) for m in members]
        plan = dataclasses.replace(space.pbt.plan, seed=seeding.population_seed(space.seed, slot))
        return PBTSpec(plan, tuple(space.setup(p)[1] for p in params),
                              tuple(seeding.trial_seed(space.seed, m) for m in members),
                              tuple(params),
                              tuple(f"population {slot} member {k}" for k in range(size)),
                              population_checkpoint(self.sweep_dir, slot))  # fmt: skip

    def checkpoints(self, agent: str, budget: Budget) -> Checkpoints | None:
        """Where a search trial is evaluated for the space's pruner (re-runs never are)."""
        pruner = self.space.pruner
        if self.kind != SEARCH or not pruner.active or not get_agent(agent).learner:
            return None
        assert budget.max_steps is not None  # the space checked it
        return Checkpoints(pruner.checkpoints(budget.max_steps), pruner.eval_episodes,
                           seeding.checkpoint_eval_seed(self.space.seed))  # fmt: skip


def draw(space: Space, seed: int) -> dict[str, Any]:
    """The searched values the random sampler seeded ``seed`` draws first."""
    study = optuna.create_study(sampler=make_sampler("random", seed))
    return space.suggest(study.ask())


def quiet_sampler() -> optuna.samplers.BaseSampler:
    """The sampler a study holds between claims, when trials are told.

    ``GridSampler.after_trial`` calls ``study.stop()`` once the grid is used up,
    which raises outside ``study.optimize``; none of our samplers needs its
    ``after_trial`` hook, so tells go through a sampler that does nothing there."""
    return optuna.samplers.RandomSampler(seed=0)
