"""A multi-objective search (``objectives:``): its trials' objective vectors, their
Pareto front, and the study as a multi-objective sampler must see it.

The search study stays a one-score study: its value is the space's
``objective`` (the greedy score by default), so its pruner, its ranking, its
best-so-far and every table read it as in any sweep. Each trial's measured
objectives are its ``objectives`` user attribute (``TrialOutcome.objectives``;
None where ``steps_to_threshold`` was never reached). ``ManyObjectives``
wraps NSGA-II or TPE so that it draws from a view of the study whose trials'
values are those vectors, under their directions: Optuna's own multi-objective
search, on a study its pruners still work on (Optuna's pruners refuse a
multi-objective study: ``Trial.report`` raises there).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import optuna
from optuna.samplers import BaseSampler
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

Objectives = Sequence[tuple[str, str]]  # (measure, "maximize" | "minimize"), in order
ATTR = "objectives"


def vector(trial: FrozenTrial) -> list[float | None] | None:
    """A finished trial's objectives as measured, or None if it has none (pruned)."""
    values = trial.user_attrs.get(ATTR)
    return list(values) if values else None


def _gains(values: Sequence[float | None], objectives: Objectives) -> tuple[float, ...]:
    """Each objective as a gain (higher is better); never reached is the worst."""
    return tuple(
        -math.inf if value is None else (value if direction == "maximize" else -value)
        for value, (_, direction) in zip(values, objectives, strict=True)
    )


def front(trials: Sequence[FrozenTrial], objectives: Objectives) -> list[FrozenTrial]:
    """The completed trials no other completed trial dominates (at least as good on
    every objective and better on one), in the order given.

    In lexicographic order of their gains, best first, a trial can be dominated
    only by one before it, and then by one already on the front: so each is
    checked against the front found so far (a few thousand trials in well under
    a second)."""
    scored = [(t, _gains(v, objectives)) for t in trials
              if t.state == TrialState.COMPLETE and (v := vector(t)) is not None
              and len(v) == len(objectives)]  # fmt: skip
    if not scored:
        return []
    gains = np.array([g for _, g in scored], dtype=np.float64)
    best_first = np.lexsort(-gains.T[::-1])
    kept: list[int] = []
    for i in best_first:
        ahead = gains[kept]
        if not ((ahead >= gains[i]).all(axis=1) & (ahead > gains[i]).any(axis=1)).any():
            kept.append(int(i))
    return [scored[i][0] for i in sorted(kept)]


class ObjectivesView:
    """The search study with each completed trial's values replaced by its objective
    vector and the study's directions by the objectives': what NSGA-II and TPE
    read (``directions``, ``_get_trials``); everything else is the study's own,
    so what a sampler stores (NSGA-II's generations) goes to the real study.
    A value never reached counts as just worse than the worst reached: finite,
    for the samplers' arithmetic, and dominated by every trial that got there."""

    def __init__(self, study: optuna.Study, objectives: Objectives) -> None:
        self._study, self._objectives = study, tuple(objectives)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._study, name)

    @property
    def directions(self) -> list[StudyDirection]:
        return [StudyDirection.MAXIMIZE if d == "maximize" else StudyDirection.MINIMIZE
                for _, d in self._objectives]  # fmt: skip

    def _is_multi_objective(self) -> bool:
        return True

    @property
    def trials(self) -> list[FrozenTrial]:
        return self.get_trials()

    def get_trials(self, deepcopy: bool = True, states: Any = None) -> list[FrozenTrial]:
        return self._get_trials(deepcopy, states)

    def _get_trials(self, deepcopy: bool = True, states: Any = None,
                    use_cache: bool = False) -> list[FrozenTrial]:  # fmt: skip
        trials = self._study._get_trials(deepcopy=False, states=states, use_cache=use_cache)
        worst = self._worst(trials)
        return [self._seen(t, worst) for t in trials]

    def _worst(self, trials: Sequence[FrozenTrial]) -> list[float]:
        """For each objective, a value just worse than any measured."""
        worst = []
        for k, (_, direction) in enumerate(self._objectives):
            seen = [v[k] for t in trials if (v := vector(t)) and len(v) > k and v[k] is not None]
            if direction == "maximize":
                worst.append(min(seen, default=0.0) - 1.0)
            else:
                worst.append(max(seen, default=0.0) + 1.0)
        return worst

    def _seen(self, trial: FrozenTrial, worst: list[float]) -> FrozenTrial:
        if trial.state != TrialState.COMPLETE:
            return trial
        values = vector(trial)
        if values is None or len(values) != len(self._objectives):
            values = [None] * len(self._objectives)
        shown = copy.copy(trial)
        shown.values = [worst[k] if v is None else float(v) for k, v in enumerate(values)]
        return shown


class ManyObjectives(BaseSampler):
    """A multi-objective sampler (NSGA-II, TPE) drawing on ``ObjectivesView``."""

    def __init__(self, inner: BaseSampler, objectives: Objectives) -> None:
        self.inner, self.objectives = inner, tuple(objectives)

    def _view(self, study: optuna.Study) -> Any:
        return ObjectivesView(study, self.objectives)

    def infer_relative_search_space(self, study, trial):  # type: ignore[no-untyped-def]
        return self.inner.infer_relative_search_space(self._view(study), trial)

    def sample_relative(self, study, trial, search_space):  # type: ignore[no-untyped-def]
        return self.inner.sample_relative(self._view(study), trial, search_space)

    def sample_independent(self, study, trial, param_name, param_distribution):  # type: ignore[no-untyped-def]
        return self.inner.sample_independent(self._view(study), trial, param_name,
                                             param_distribution)  # fmt: skip

    def before_trial(self, study, trial):  # type: ignore[no-untyped-def]
        self.inner.before_trial(self._view(study), trial)

    def after_trial(self, study, trial, state, values):  # type: ignore[no-untyped-def]
        self.inner.after_trial(self._view(study), trial, state, values)

    def reseed_rng(self) -> None:
        self.inner.reseed_rng()
