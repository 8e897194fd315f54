"""Where a sweep stands: which trials count towards its plan, and how many have finished.

The rule a running sweep keeps to (claims, the driver's counts, the live panel)
and the one a report reads back, in one place.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from typing import Any

from optuna.trial import FrozenTrial, TrialState


def counts_towards_plan(trial: FrozenTrial) -> bool:
    """Whether a trial takes one of the planned slots."""
    if trial.state == TrialState.FAIL:
        return trial.user_attrs.get("counted", True)
    return True


def finished_in_plan(trial: FrozenTrial) -> bool:
    """Whether a trial is one of the planned slots and has finished (any end state)."""
    return trial.state.is_finished() and counts_towards_plan(trial)


@dataclass
class Standing:
    """Where one phase of a sweep stands."""

    phase: str
    planned: int
    finished: int
    running: int
    pruned: int
    pruned_reasons: Counter[str]  # stop reason -> pruned trials
    failed: int
    best: FrozenTrial | None
    done_units: float  # finished trials plus the budget fraction of running ones

    @property
    def complete(self) -> bool:
        """Some trials were planned and every one of them has finished."""
        return self.planned > 0 and self.finished == self.planned


def standing(phase: str, planned: int, trials: list[FrozenTrial], live: list[dict[str, Any]],
             unit_steps: float | None = None) -> Standing:  # fmt: skip
    """Where a phase stands. ``done_units`` counts finished trials plus the budget
    fraction of running ones; with ``unit_steps`` (a pruned sweep, whose trials
    stop at different steps: ``Pruner.expected_steps``) it counts env steps spent,
    finished and running, in units of that many steps."""
    counted = [t for t in trials if counts_towards_plan(t)]
    finished = [t for t in counted if t.state.is_finished()]
    complete = [t for t in finished if t.state == TrialState.COMPLETE and t.value is not None]
    pruned = [t for t in finished if t.state == TrialState.PRUNED]
    running = [e for r in live if r.get("phase") == phase for e in r["trials"]]
    return Standing(
        phase=phase,
        planned=planned or len(counted),
        finished=len(finished),
        running=sum(1 for t in trials if t.state == TrialState.RUNNING),
        pruned=len(pruned),
        pruned_reasons=Counter(stopped(t) for t in pruned),
        failed=sum(1 for t in finished if t.state == TrialState.FAIL),
        best=max(complete, key=lambda t: t.value, default=None),
        done_units=(
            len(finished) + sum(fraction_done(e) for e in running)
            if unit_steps is None
            else (sum(run_steps(t) or 0 for t in finished)
                  + sum(e["steps"] for e in running)) / unit_steps
        ),
    )  # fmt: skip


def run_steps(trial: FrozenTrial) -> int | None:
    """The env steps a trial's run trained (of a trial of several seeds, its first
    seed's: its ``steps`` are all of theirs, and the live panel follows its first)."""
    seeds = trial.user_attrs.get("seeds")
    if seeds and isinstance(seeds, list) and isinstance(seeds[0], dict):
        return seeds[0].get("steps")
    return trial.user_attrs.get("steps")


def stopped(trial: FrozenTrial) -> str:
    """Why a pruned trial stopped: "diverged", or where its pruner stopped it."""
    reason = trial.user_attrs.get("stop_reason", "pruned")
    steps = run_steps(trial)
    if reason == "pruned" and isinstance(steps, int):
        return f"at {steps:,} steps"
    return str(reason)


def fraction_done(entry: dict[str, Any]) -> float:
    """How far through its budget a trial is, 0..1 (whichever limit is nearer)."""
    parts = [
        entry[done] / entry[limit]
        for done, limit in (("steps", "max_steps"), ("episodes", "max_episodes"))
        if entry.get(limit)
    ]
    return min(1.0, max(parts, default=0.0))
