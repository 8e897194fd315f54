"""What the trainer spends around LunarLander's own ``step``, on the K=32 mix's own trajectories.

The K=32 mix of ``bench/run.py`` trains for ``--steps`` env steps per agent
while every tick's actions are recorded. The same actions are then played
again, from the same env seeds, five ways, the first four doing exactly the
same physics:

- **LunarLander.step**: the env itself, without Gymnasium's wrappers (an
  episode cut at its 1,000th step, as ``TimeLimit`` would);
- **gym.make's env**: ``env.step`` of what ``gym.make`` returns (``TimeLimit``,
  ``OrderEnforcing``, ``PassiveEnvChecker``), as the engine called it until
  issue 37;
- **the engine's env**: ``EnvSpec.make(checks=False)``, ``TimeLimit`` alone,
  as the engine calls it now;
- **through the engine**: ``agents.population.Population`` with a learner that
  hands back the recorded actions and learns nothing: the engine's envs plus
  everything it does at a tick around them (the observation rows, the
  rewards, the episode and budget bookkeeping, the stop checks);
- **the engine alone**: the same, each env's ``step`` replaced by one that
  returns a fixed observation at once (no episode ends): the engine's own
  work per agent step, with nothing of the env's.

The differences are what the wrappers and the engine cost per agent env
step. The ways are timed in turn, in a rotating order, for ``--rounds``
rounds, by the thread's CPU time (``time.thread_time``: what a busy machine
changes least); each line gives the median and the range of the rounds, in
microseconds per agent env step, on one thread.

    python bench/env_overhead.py [--steps 5000] [--rounds 5]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

EPISODE_CAP = 1000  # LunarLander-v3's registered limit


def record_actions(steps: int) -> list[list[int]]:
    """Each tick's actions of the K=32 mix training for ``steps`` env steps per agent."""
    from run import ROWS, _row_values

    from agents import Budget, EnvSpec, make_config
    from agents.dqn import DQNLearner, train_population

    ticks: list[list[int]] = []
    act = DQNLearner.act

    def recording(self: Any, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        actions = act(self, members, obs)
        ticks.append(actions.tolist())
        return actions

    DQNLearner.act = recording  # type: ignore[method-assign]
    try:
        configs = [make_config("dqn", values) for values in _row_values(ROWS["k32-mix"])]
        train_population(configs, list(range(len(configs))), EnvSpec(), Budget(max_steps=steps))
    finally:
        DQNLearner.act = act  # type: ignore[method-assign]
    return ticks


def play_envs(ticks: list[list[int]], wrappers: str) -> float:
    """Seconds to play the recorded ticks on bare envs (``wrappers="none"``), through
    ``gym.make``'s wrappers (``"checks"``) or through the engine's (``"lean"``)."""
    from agents.base import EnvSpec

    agents = len(ticks[0])
    made = [EnvSpec().make(checks=wrappers == "checks") for _ in range(agents)]
    envs = [env.unwrapped for env in made] if wrappers == "none" else made
    for seed, env in enumerate(made):
        env.reset(seed=seed)
    lengths = [0] * agents
    start = time.thread_time()
    for actions in ticks:
        for k, action in enumerate(actions):
            env = envs[k]
            _, _, terminated, truncated, _ = env.step(action)
            lengths[k] += 1
            if terminated or truncated or lengths[k] == EPISODE_CAP:
                env.reset()
                lengths[k] = 0
    return time.thread_time() - start


class _Replaying:
    """A stacked learner that acts as recorded and learns nothing."""

    def __init__(self, ticks: list[list[int]]) -> None:
        self.ticks = iter(ticks)

    def admit(self, member: int, config: Any, seed: int) -> None:
        pass

    def release(self, members: np.ndarray) -> None:
        pass

    def act(self, members: np.ndarray, obs: np.ndarray) -> np.ndarray:
        return np.asarray(next(self.ticks), dtype=np.int64)

    def observe(self, *args: Any) -> None:
        pass

    def end_episode(self, member: int) -> float:
        return 0.0

    def diverged(self, member: int) -> bool:
        return False

    def policy(self, member: int) -> None:
        return None

    def weights(self, member: int) -> None:
        return None


def play_engine(ticks: list[list[int]], stub_envs: bool = False) -> float:
    """Seconds to play the recorded ticks through the population engine; with
    ``stub_envs``, on envs whose ``step`` does nothing but return a fixed observation."""
    from agents.base import Budget, EnvSpec
    from agents.population import Population

    population = Population(_Replaying(ticks), EnvSpec(), on_finish=lambda k, result: None)
    for seed in range(len(ticks[0])):
        population.admit(None, seed, Budget(max_steps=len(ticks)))
    if stub_envs:
        still = (np.zeros(8, dtype=np.float32), 0.0, False, False, {})
        for member in population.members.values():
            member.env.step = lambda action: still
    start = time.thread_time()
    population.run()
    return time.thread_time() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="env steps per agent")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    from agents.base import use_one_core

    use_one_core()
    ticks = record_actions(args.steps)
    agent_steps = len(ticks) * len(ticks[0])
    ways = {
        "LunarLander.step": lambda: play_envs(ticks, "none"),
        "gym.make's env": lambda: play_envs(ticks, "checks"),
        "the engine's env (TimeLimit)": lambda: play_envs(ticks, "lean"),
        "through the engine": lambda: play_engine(ticks),
        "the engine alone (envs stubbed)": lambda: play_engine(ticks, stub_envs=True),
    }
    names = list(ways)
    spent: dict[str, list[float]] = {name: [] for name in names}
    for number in range(args.rounds):
        for name in names[number % len(names) :] + names[: number % len(names)]:
            spent[name].append(ways[name]() / agent_steps * 1e6)
    print(f"K=32 mix, {args.steps} env steps per agent, {args.rounds} rounds: "
          "us per agent env step (median, range)")  # fmt: skip
    medians = {name: float(np.median(values)) for name, values in spent.items()}
    for name in names:
        low, high = min(spent[name]), max(spent[name])
        print(f"  {name:32s} {medians[name]:6.2f}  [{low:.2f}, {high:.2f}]")
    print(f"  {'gym.make wrappers':32s} {medians[names[1]] - medians[names[0]]:6.2f}")
    print(f"  {'TimeLimit alone':32s} {medians[names[2]] - medians[names[0]]:6.2f}")
    print(f"  {'the engine around its envs':32s} {medians[names[3]] - medians[names[2]]:6.2f}")
    out = ROOT / "results" / "bench" / "env_overhead.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"steps": args.steps, "rounds": spent}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
