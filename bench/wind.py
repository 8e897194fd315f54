"""Does LunarLander-v2's wind explain the value heuristic's gap with wind? Measured both ways.

Plays Diallo & Chupik's value heuristic (and Gymnasium's own controller) for
N consecutive episodes on one env, seeded once at the first reset, as a
script that simulates "1000 episodes" would: on ``LunarLander-v3`` with wind,
which draws a fresh wind phase at every reset, and on
``LunarLanderCarriedWind-v3`` (``agents.lunar_wind``), where the phase carries
over from one episode to the next as in version 2. Prints each mean with its
standard error and the difference in combined standard errors, and writes
``results/bench/wind-seed<S>.json`` (one file per seed, so seeds 0 and 1 keep both).

    python bench/wind.py [--episodes 1000] [--seed 0]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.base import EnvSpec  # noqa: E402
from agents.heuristics import (  # noqa: E402
    GymHeuristicPolicy,
    ValueHeuristicConfig,
    ValueHeuristicPolicy,
)
from agents.lunar_wind import ENV_ID  # noqa: E402

VARIANTS = {"v3 (phase drawn at every reset)": EnvSpec("LunarLander-v3", {"enable_wind": True}),
            "v2's rule (phase carried over)": EnvSpec(ENV_ID)}  # fmt: skip
POLICIES = {"value heuristic": ValueHeuristicPolicy(ValueHeuristicConfig()),
            "Gymnasium's heuristic": GymHeuristicPolicy()}  # fmt: skip


def consecutive_episodes(policy, env_spec: EnvSpec, episodes: int, seed: int) -> np.ndarray:
    env = env_spec.make()
    returns = np.zeros(episodes)
    obs, _ = env.reset(seed=seed)
    for episode in range(episodes):
        done = False
        while not done:
            action = int(policy.act(np.asarray(obs, dtype=np.float32)[None])[0])
            obs, reward, terminated, truncated, _ = env.step(action)
            returns[episode] += reward
            done = terminated or truncated
        obs, _ = env.reset()
    env.close()
    return returns


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rows = {}
    print(f"| policy | wind | mean (SEM) over {args.episodes} episodes | solved | seconds |")
    print("| --- | --- | --- | --- | --- |")
    for policy_name, policy in POLICIES.items():
        for wind, env_spec in VARIANTS.items():
            start = time.perf_counter()
            returns = consecutive_episodes(policy, env_spec, args.episodes, args.seed)
            seconds = time.perf_counter() - start
            sem = float(returns.std(ddof=1) / math.sqrt(len(returns)))
            rows[f"{policy_name}, {wind}"] = {"mean": float(returns.mean()), "sem": sem,
                                              "solved": float((returns >= 200).mean()),
                                              "seconds": round(seconds, 1)}  # fmt: skip
            print(f"| {policy_name} | {wind} | {returns.mean():.2f} ({sem:.2f}) | "
                  f"{(returns >= 200).mean():.0%} | {seconds:.0f} |", flush=True)  # fmt: skip
        fresh, carried = (rows[f"{policy_name}, {wind}"] for wind in VARIANTS)
        gap = (carried["mean"] - fresh["mean"]) / math.hypot(fresh["sem"], carried["sem"])
        print(f"|  | carried over - v3 | {carried['mean'] - fresh['mean']:+.2f}, "
              f"{gap:+.1f} combined SEM | | |")  # fmt: skip
    from sweeper.results.artifacts import write_json_atomic

    target = ROOT / "results" / "bench" / f"wind-seed{args.seed}.json"
    payload = {"date": time.strftime("%Y-%m-%d"), "episodes": args.episodes, "seed": args.seed,
               "rows": rows}  # fmt: skip
    write_json_atomic(target, payload)
    print(f"\nwritten to {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
