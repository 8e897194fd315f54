"""One trial, start to finish: build the config, train, evaluate, write artifacts.

``sweeper run`` (through the workers) and ``sweeper train`` both come here,
so a single run and a sweep trial produce exactly the same files.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents import Budget, EnvSpec, Reporter, RunResult, get_agent, make_config
from agents.config import config_to_dict
from agents.evaluation import evaluate
from sweeper.results import artifacts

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
    objective: str = "eval"  # "eval": greedy evaluation mean; "train_last100"
    meta: dict[str, Any] = field(default_factory=dict)  # trial number, label, params...


@dataclass(frozen=True)
class TrialOutcome:
    objective: float | None  # None when pruned
    pruned: bool
    stop_reason: str
    steps: int
    episodes: int
    train_last100: float
    eval_mean: float | None
    wall_time_s: float  # from the start of its population to its artifacts written
    population: int = 1  # agents trained side by side with it (itself included)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


OutcomeCallback = Callable[[int, TrialOutcome], None]


def run_trials(
    specs: Sequence[TrialSpec],
    out_dirs: Sequence[Path],
    reporters: Sequence[Reporter | None] | None = None,
    on_done: OutcomeCallback | None = None,
) -> list[TrialOutcome]:
    """Train, evaluate and write several trials of one agent, env and budget.

    Agents that can train a population train them all at once; the others
    one after another. ``on_done(k, outcome)`` is called as each finishes.
    """
    first = specs[0]
    if any((s.agent, s.env, s.budget) != (first.agent, first.env, first.budget) for s in specs):
        raise ValueError("trials trained together must share agent, env and budget")
    agent = get_agent(first.agent)
    configs = [make_config(s.agent, s.values) for s in specs]
    reporters = list(reporters or [None] * len(specs))
    start = time.perf_counter()
    outcomes: list[TrialOutcome | None] = [None] * len(specs)

    def finish(k: int, result: RunResult) -> None:
        outcomes[k] = _evaluate_and_write(
            specs[k], configs[k], result, out_dirs[k], start, len(specs)
        )
        if on_done is not None:
            on_done(k, outcomes[k])

    if agent.train_population is not None:
        agent.train_population(
            configs,
            [s.seed for s in specs],
            first.env,
            first.budget,
            reporters,
            on_finish=finish,
        )
    else:
        for k, (spec, config) in enumerate(zip(specs, configs, strict=True)):
            finish(k, agent.train(config, spec.env, spec.seed, spec.budget, reporters[k]))
    return [o for o in outcomes if o is not None]


def run_trial(spec: TrialSpec, out_dir: Path, reporter: Reporter | None = None) -> TrialOutcome:
    """Train and evaluate ``spec``; write its artifacts atomically into ``out_dir``."""
    return run_trials([spec], [out_dir], [reporter])[0]


def _evaluate_and_write(
    spec: TrialSpec, config: Any, result: RunResult, out_dir: Path, start: float, population: int
) -> TrialOutcome:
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
        eval_mean=eval_mean,
        wall_time_s=time.perf_counter() - start,
        population=population,
    )
    _write(out_dir, spec, config, result, returns, outcome)
    return outcome


def _objective(name: str, result: RunResult, eval_mean: float | None) -> float:
    value = eval_mean if name == "eval" else result.last100_mean
    if value is None or not math.isfinite(value):
        raise ValueError(f"objective {name!r} is not a finite number ({value})")
    return value


def _write(
    out_dir: Path,
    spec: TrialSpec,
    config: Any,
    result: RunResult,
    returns: np.ndarray,
    outcome: TrialOutcome,
) -> None:
    record = {
        "agent": spec.agent,
        "config": config_to_dict(config),
        "seed": spec.seed,
        "eval_seed": spec.eval_seed,
        "eval_episodes": spec.eval_episodes,
        "objective": spec.objective,
        "env": spec.env.to_dict(),
        "budget": spec.budget.to_dict(),
        **spec.meta,
    }

    def fill(folder: Path) -> None:
        artifacts.write_file_atomic(folder / "scores.npy", artifacts.npy_bytes(result.scores))
        if result.losses is not None:
            artifacts.write_file_atomic(folder / "losses.npy", artifacts.npy_bytes(result.losses))
        artifacts.write_file_atomic(folder / "eval.npy", artifacts.npy_bytes(returns))
        if result.weights is not None:
            artifacts.write_file_atomic(
                folder / "weights.pt", artifacts.torch_bytes(result.weights)
            )
        artifacts.write_json_atomic(folder / "config.json", record)
        artifacts.write_json_atomic(folder / "result.json", outcome.to_dict())

    artifacts.write_dir_atomic(out_dir, fill)
