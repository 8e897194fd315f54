"""Greedy evaluation of DQN agents every 100k env steps, several seeds at once.

Trains the seeds side by side as one population (each agent trains exactly
as it would alone), and every ``--every`` steps evaluates each agent's greedy
policy on the same 100 episodes. This is how the default budget of
``random_dqn`` was chosen (README, "Budgets").

    python bench/checkpoints.py --seeds 0,1,2,3 --steps 600000 \\
        --set lr=5e-4 --set gamma=0.99 --set batch_size=128 --set hidden_size=128
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from agents import Budget, EnvSpec, make_config
from agents.base import use_one_core
from agents.dqn import DQNLearner
from agents.evaluation import evaluate
from agents.population import Population
from sweeper.cli import parse_assignments

EVAL_SEED = 10_000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2,3")
    parser.add_argument("--steps", type=int, default=600_000)
    parser.add_argument("--every", type=int, default=100_000)
    parser.add_argument("--set", dest="values", action="append", default=[])
    args = parser.parse_args()
    use_one_core()
    seeds = [int(s) for s in args.seeds.split(",")]
    config = make_config("dqn", parse_assignments(args.values, "--set"))
    env = EnvSpec()
    population = Population(DQNLearner(env), env)
    for seed in seeds:
        population.admit(config, seed, Budget(max_steps=args.steps))
    marks = list(range(args.every, args.steps, args.every))
    curves: dict[int, list[str]] = {s: [] for s in seeds}
    start = time.perf_counter()
    while population.running:
        population.step()
        if marks and population.steps and min(population.steps.values()) >= marks[0]:
            for k, seed in enumerate(seeds):
                score = evaluate(population.greedy_policy(k), env, 100, EVAL_SEED).mean()
                curves[seed].append(f"{marks[0] // 1000}k:{score:.0f}")
            marks.pop(0)
    for k, seed in enumerate(seeds):
        result = population.results[k]
        final = evaluate(result.policy, env, 100, EVAL_SEED).mean()
        print(f"seed {seed}: {' '.join(curves[seed])} {args.steps // 1000}k:{final:.0f} "
              f"({result.episodes} episodes)")  # fmt: skip
    print(f"{time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
