"""EnvPool's LunarLander-v3 beside Gymnasium's: throughput and returns.

Steps K environments with random actions, then plays Gymnasium's own
heuristic controller and uniform random actions for N episodes in each
backend, and compares the mean returns with Welch's t-test. Needs EnvPool
(``pip install envpool``); it is not a dependency of the project.

    python bench/envpool_compare.py [--episodes 500] [--envs 32]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
from gymnasium.envs.box2d.lunar_lander import heuristic

ROOT = Path(__file__).resolve().parent.parent
NOT_CONTINUOUS = SimpleNamespace(unwrapped=SimpleNamespace(continuous=False))


def gym_throughput(envs: int, steps: int) -> float:
    pool = [gym.make("LunarLander-v3") for _ in range(envs)]
    for i, env in enumerate(pool):
        env.reset(seed=i)
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps // envs):
        actions = rng.integers(0, 4, envs)
        for env, action in zip(pool, actions, strict=True):
            _, _, terminated, truncated, _ = env.step(int(action))
            if terminated or truncated:
                env.reset()
    return steps / (time.perf_counter() - start)


def envpool_throughput(envpool, envs: int, steps: int) -> float:
    pool = envpool.make("LunarLander-v3", env_type="gymnasium", num_envs=envs, seed=0,
                        num_threads=1)  # fmt: skip
    pool.reset()
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    for _ in range(steps // envs):
        pool.step(rng.integers(0, 4, envs))  # EnvPool resets finished envs itself
    return steps / (time.perf_counter() - start)


def gym_returns(policy: str, episodes: int) -> np.ndarray:
    env = gym.make("LunarLander-v3")
    rng = np.random.default_rng(1)
    returns = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        total, done = 0.0, False
        while not done:
            action = heuristic(NOT_CONTINUOUS, obs) if policy == "heuristic" else rng.integers(4)
            obs, reward, terminated, truncated, _ = env.step(int(action))
            total += reward
            done = terminated or truncated
        returns.append(total)
    return np.asarray(returns)


def envpool_returns(envpool, policy: str, episodes: int, envs: int) -> np.ndarray:
    pool = envpool.make("LunarLander-v3", env_type="gymnasium", num_envs=envs, seed=20_000,
                        num_threads=1)  # fmt: skip
    obs, _ = pool.reset()
    rng = np.random.default_rng(2)
    totals = np.zeros(envs)
    returns: list[float] = []
    while len(returns) < episodes:
        if policy == "heuristic":
            actions = np.array([heuristic(NOT_CONTINUOUS, o) for o in obs])
        else:
            actions = rng.integers(0, 4, envs)
        obs, reward, terminated, truncated, _ = pool.step(actions)
        totals += reward
        for k in np.flatnonzero(terminated | truncated):
            returns.append(float(totals[k]))
            totals[k] = 0.0
    return np.asarray(returns[:episodes])


def welch(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Welch's t statistic and a two-sided p-value (normal approximation: n is large)."""
    se = math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    t = (a.mean() - b.mean()) / se
    return t, math.erfc(abs(t) / math.sqrt(2))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--envs", type=int, default=32)
    parser.add_argument("--steps", type=int, default=200_000)
    args = parser.parse_args()
    try:
        import envpool
    except ImportError:
        print("envpool is not installed: pip install envpool", file=sys.stderr)
        return 2
    out = {"envpool": envpool.__version__, "envs": args.envs, "episodes": args.episodes}
    out["gym_steps_per_s"] = gym_throughput(args.envs, args.steps)
    out["envpool_steps_per_s"] = envpool_throughput(envpool, args.envs, args.steps)
    print(
        f"random-action stepping, {args.envs} envs, one core: gymnasium "
        f"{out['gym_steps_per_s']:.0f} steps/s, envpool {out['envpool_steps_per_s']:.0f}"
    )
    for policy in ("heuristic", "random"):
        a = gym_returns(policy, args.episodes)
        b = envpool_returns(envpool, policy, args.episodes, args.envs)
        t, p = welch(a, b)
        out[policy] = {"gym_mean": a.mean(), "gym_sem": a.std(ddof=1) / math.sqrt(len(a)),
                       "envpool_mean": b.mean(), "envpool_sem": b.std(ddof=1) / math.sqrt(len(b)),
                       "welch_t": t, "p": p}  # fmt: skip
        print(
            f"{policy:>9}: gymnasium {a.mean():7.2f} +- {out[policy]['gym_sem']:.2f}, "
            f"envpool {b.mean():7.2f} +- {out[policy]['envpool_sem']:.2f} "
            f"(Welch t {t:.2f}, p {p:.3f}, {args.episodes} episodes each)"
        )
    path = ROOT / "results" / "bench" / "envpool.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"written to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
