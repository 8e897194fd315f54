"""``make bench``: env steps per second, this project against Stable-Baselines3.

One command, one run, same machine: every row trains DQN on LunarLander-v3
for the same number of env steps per agent in a fresh single-threaded
process (one core), and reports env steps per second summed over the
population, with its ratio to Stable-Baselines3's DQN at identical
hyperparameters. Results also go to ``results/bench/bench.json``.

    python bench/run.py [--steps 20000] [--rows sb3,k1,...] [--rounds 1]
                        [--split ROW [--stub-env]] [--profile ROW]
"""

from __future__ import annotations

import argparse
import cProfile
import datetime as dt
import json
import os
import platform
import pstats
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

# Gülsøy's Configuration-3 and the settings every row shares.
CONFIG = {"lr": 5e-4, "gamma": 0.99, "batch_size": 128, "hidden_size": 128,
          "buffer_size": 100_000, "learning_starts": 1000, "train_every": 4,
          "target_update_interval": 4, "tau": 1e-3}  # fmt: skip
WARM_UP_STEPS = 1_200  # past learning_starts: every kernel a row calls has run once
ROWS: dict[str, dict[str, Any]] = {
    "sb3": {"what": "Stable-Baselines3 DQN, hidden 128, batch 128", "agents": 1},
    "k1": {"what": "this project, K=1, hidden 128, batch 128", "agents": 1, "hidden": 128},
    "k8-h64": {"what": "K=8, hidden 64, batch 64", "agents": 8, "hidden": 64},
    "k32-h64": {"what": "K=32, hidden 64, batch 64", "agents": 32, "hidden": 64},
    "k8-h128": {"what": "K=8, hidden 128, batch 128", "agents": 8, "hidden": 128},
    "k32-h128": {"what": "K=32, hidden 128, batch 128", "agents": 32, "hidden": 128},
    "k32-mix": {"what": "K=32, Gülsøy's space mix (random_dqn slots 0-31)", "agents": 32,
                "mix": True},
    "k128-mix": {"what": "K=128, the mix at four times a sweep's population of 32", "agents": 128,
                 "mix": True},
    "k32-mix-tb": {"what": "k32-mix, each agent writing its TensorBoard run as a sweep's do",
                   "agents": 32, "mix": True, "tensorboard": True},
}  # fmt: skip


def measure(row: str, steps: int) -> dict[str, Any]:
    """Train one row's agents for ``steps`` env steps each; runs in its own process,
    after ``warm_up`` (untimed)."""
    from agents.base import use_one_core

    use_one_core()
    spec = ROWS[row]
    warm_up(row)
    if row == "sb3":
        return _measure_sb3(steps)
    from agents import Budget, EnvSpec, make_config
    from agents.dqn import train_population

    configs = [make_config("dqn", values) for values in _row_values(spec)]
    seeds = list(range(len(configs)))
    reporters = boards = None
    if spec.get("tensorboard"):
        import tempfile

        from sweeper.results.tensorboard import TrialBoard

        folder = Path(tempfile.mkdtemp(prefix="bench-tb-"))
        boards = [TrialBoard(folder / str(k)) for k in seeds]
        reporters = [_BoardReporter(board) for board in boards]
    start = time.perf_counter()
    train_population(configs, seeds, EnvSpec(), Budget(max_steps=steps), reporters)
    for board in boards or ():
        board.close()  # the last events written: part of the cost
    seconds = time.perf_counter() - start
    if boards:
        shutil.rmtree(folder)
    return {"env_steps": steps * len(configs), "seconds": seconds}


class _BoardReporter:
    """What a worker's reporter does with each episode, without a study."""

    def __init__(self, board: Any) -> None:
        self.board = board

    def report(self, value: float, episodes: int, steps: int) -> None:
        pass

    def should_stop(self) -> bool:
        return False

    def episode(self, episode: Any) -> None:
        self.board.episode(episode)


def _row_values(spec: dict[str, Any]) -> list[dict[str, Any]]:
    if spec.get("mix"):
        import optuna

        from sweeper.results.study import SEARCH
        from sweeper.run.phases import Phase
        from sweeper.space import load_space

        space = load_space("random_dqn")
        phase = Phase(SEARCH, space, ROOT / "results")
        study = optuna.create_study(direction="maximize")
        values = []
        for slot in range(spec["agents"]):
            study.sampler = phase.sampler(slot)
            params = space.suggest(study.ask())
            values.append({**CONFIG, **space.fixed, **params})
        return values
    hidden = spec["hidden"]
    return [{**CONFIG, "hidden_size": hidden, "batch_size": hidden}] * spec["agents"]


def _sb3_model(seed: int = 0) -> Any:
    import gymnasium as gym
    from stable_baselines3 import DQN
    from stable_baselines3.common.logger import Logger

    env = gym.make("LunarLander-v3")
    model = DQN(
        "MlpPolicy", env, learning_rate=CONFIG["lr"], gamma=CONFIG["gamma"],
        batch_size=CONFIG["batch_size"], buffer_size=CONFIG["buffer_size"],
        learning_starts=CONFIG["learning_starts"], train_freq=CONFIG["train_every"],
        gradient_steps=1, target_update_interval=CONFIG["target_update_interval"],
        tau=CONFIG["tau"], policy_kwargs={"net_arch": [128, 128]}, device="cpu", seed=seed,
        verbose=0,
    )  # fmt: skip
    # A logger with no outputs: SB3's default one makes an empty SB3-<date> folder in /tmp.
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def _measure_sb3(steps: int) -> dict[str, Any]:
    model = _sb3_model()
    start = time.perf_counter()
    model.learn(total_timesteps=steps)
    return {"env_steps": steps, "seconds": time.perf_counter() - start}


def run_row(row: str, steps: int) -> dict[str, Any]:
    """``measure`` in a fresh single-threaded process."""
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, __file__, "--measure", row, "--steps", str(steps)],
        capture_output=True, text=True, env=env, cwd=ROOT, check=False,
    )  # fmt: skip
    if done.returncode != 0:
        raise RuntimeError(f"bench row {row} failed:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


_WARMED: set[str] = set()


def warm_up(row: str) -> None:
    """Train a throwaway agent of ``row``'s kind (SB3's, or this project's with the
    row's first configuration) for ``WARM_UP_STEPS`` in this process, once, before
    anything of the row is timed, as a worker has done by its second trial: what a
    process pays once is then outside every row's clock alike (SB3's imports and
    model were already; this project's numba import and kernel loads, about 0.5 s of
    a 5 s K=1 row on 2026-12-24, and in a fresh clone their compiling, 15.6 s against
    5.6 in round 1 that day, were inside it)."""
    kind = "sb3" if row == "sb3" else "ours"
    if kind in _WARMED:
        return
    _WARMED.add(kind)
    if kind == "sb3":
        _sb3_model(seed=1).learn(total_timesteps=WARM_UP_STEPS)
        return
    from agents import Budget, EnvSpec, make_config
    from agents.dqn import train_population

    config = make_config("dqn", _row_values(ROWS[row])[0])
    train_population([config], [1], EnvSpec(), Budget(max_steps=WARM_UP_STEPS))


def measure_rounds(rows: list[str], steps: int, rounds: int) -> dict[str, dict[str, Any]]:
    """Each row measured ``rounds`` times, the rows in order in the first round, in
    reverse order in the second and so on, so that no row always runs early or late
    in the machine's drift. A row's rate is its median over the rounds; its ratio is
    that median over the ``sb3`` row's; ``ratio_by_round`` holds each round's ratio
    to the SB3 row of the same round, the spread a reader needs to judge one run."""
    import statistics

    rates: dict[str, list[float]] = {row: [] for row in rows}
    env_steps: dict[str, int] = {}
    for number in range(rounds):
        for row in rows if number % 2 == 0 else rows[::-1]:
            done = run_row(row, steps)
            env_steps[row] = done["env_steps"]
            rates[row].append(done["env_steps"] / done["seconds"])
            print(f"  round {number + 1}/{rounds}: {row} {rates[row][-1]:.0f} env steps/s",
                  flush=True)  # fmt: skip
    medians = {row: statistics.median(rate) for row, rate in rates.items()}
    return {row: {"env_steps": env_steps[row], "steps_per_s": medians[row],
                  "steps_per_s_by_round": rate, "ratio_to_sb3": medians[row] / medians["sb3"],
                  "ratio_by_round": [r / b for r, b in zip(rate, rates["sb3"], strict=True)]}
            for row, rate in rates.items()}  # fmt: skip


def split(row: str, steps: int, stub_env: bool = False) -> dict[str, float]:
    """Microseconds per agent env step spent in each part of a training tick,
    by wrapping the methods that do each part with timers. With ``stub_env``, each
    env's step hands back a stored observation at once and no episode ends: the
    learner's parts with no Box2D between them, which shows what the env and the
    learner cost each other in the caches (the learning's arithmetic is the same:
    a gradient step every 4 env steps from the same step on)."""
    import collections
    import itertools

    import gymnasium.wrappers.common as wrappers
    import numpy as np

    import agents.dqn as dqn
    import agents.population as population
    from agents import EnvSpec
    from agents.replay import ReplayRing

    warm_up(row)  # before the timers: they would count it
    spent: collections.Counter[str] = collections.Counter()
    if stub_env:
        obs_dim = EnvSpec().dims()[0]
        stored = np.random.default_rng(0).standard_normal((4096, obs_dim)).astype(np.float32)
        ticks = itertools.count()

        def stub_step(self: Any, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
            observation = stored[next(ticks) % len(stored)]
            return observation.copy(), float(observation[0]), False, False, {}

        wrappers.TimeLimit.step = stub_step

    def timed(owner: Any, method: str, part: str) -> None:
        inner = getattr(owner, method)

        def wrapper(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[part] += time.perf_counter() - start

        setattr(owner, method, wrapper)

    timed(wrappers.TimeLimit, "step", "env step (Gymnasium)")
    timed(wrappers.TimeLimit, "reset", "env reset (Gymnasium)")
    timed(dqn.DQNLearner, "act", "acting (forward + epsilon)")
    timed(ReplayRing, "add", "replay add")
    timed(ReplayRing, "sample", "replay sample")
    timed(dqn._Group, "learn", "learning (incl. replay sample)")
    timed(dqn._Group, "update_target", "target update")
    timed(population.Population, "step", "whole tick")
    result = measure(row, steps)
    per_step = {part: seconds / result["env_steps"] * 1e6 for part, seconds in spent.items()}
    per_step["whole run"] = result["seconds"] / result["env_steps"] * 1e6
    return per_step


def profile(row: str, steps: int) -> None:
    warm_up(row)  # before the profiler: a process's one-off costs are not the row's
    profiler = cProfile.Profile()
    profiler.enable()
    measure(row, steps)
    profiler.disable()
    pstats.Stats(profiler).sort_stats("tottime").print_stats(25)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000, help="env steps per agent")
    parser.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows")
    parser.add_argument("--rounds", type=int, default=1,
                        help="measure every row this many times, in alternating order, "
                             "and report the medians (default 1)")  # fmt: skip
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    parser.add_argument("--profile", metavar="ROW", help="cProfile one row instead")
    parser.add_argument("--split", metavar="ROW", help="time each part of one row instead")
    parser.add_argument("--stub-env", action="store_true",
                        help="with --split: each env's step returns a stored observation at "
                             "once (the learner's parts without the env between them)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "bench" / "bench.json")
    args = parser.parse_args()
    if args.stub_env and not args.split:
        print("bench: error: --stub-env: only with --split ROW", file=sys.stderr)
        return 2
    if args.measure:
        print(json.dumps(measure(args.measure, args.steps)))
        return 0
    if args.profile:
        profile(args.profile, args.steps)
        return 0
    if args.split:
        parts = split(args.split, args.steps, args.stub_env)
        whole = parts["whole run"]
        stubbed = ", envs stubbed" if args.stub_env else ""
        print(f"\n{args.split}, {args.steps} env steps per agent{stubbed}: us per agent env step\n")
        print(f"| {'part':<32} | {'us':>6} | {'share':>5} |")
        print(f"|{'-' * 34}|{'-' * 8}|{'-' * 7}|")
        for part, us in sorted(parts.items(), key=lambda item: -item[1]):
            print(f"| {part:<32} | {us:>6.1f} | {us / whole:>5.0%} |")
        return 0
    rows = [r.strip() for r in args.rows.split(",") if r.strip()]
    unknown = [r for r in rows if r not in ROWS]
    if unknown:
        print(f"bench: error: --rows: unknown {unknown}; known: {', '.join(ROWS)}",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.rounds < 1:
        print(f"bench: error: --rounds: expected 1 or more, got {args.rounds}", file=sys.stderr)
        return 2
    if "sb3" not in rows:
        rows.insert(0, "sb3")  # every ratio needs the baseline of this same run
    results = measure_rounds(rows, args.steps, args.rounds)
    several = args.rounds > 1
    medians = f", the median of {args.rounds} rounds" if several else ""
    print(f"\nDQN on LunarLander-v3, {args.steps} env steps per agent, one core each{medians}:\n")
    columns = ["row", "what", "env steps/s", "x SB3"] + (["x SB3 by round"] if several else [])
    print("| " + " | ".join(columns) + " |")
    print("|" + "|".join("---" for _ in columns) + "|")
    for row, result in results.items():
        cells = [row, ROWS[row]["what"], f"{result['steps_per_s']:.0f}",
                 f"{result['ratio_to_sb3']:.2f}"]  # fmt: skip
        if several:
            cells.append(", ".join(f"{ratio:.2f}" for ratio in result["ratio_by_round"]))
        print("| " + " | ".join(cells) + " |")
    payload = {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "machine": f"{platform.node()} {platform.machine()}, {os.cpu_count()} cores",
        "python": platform.python_version(),
        "steps_per_agent": args.steps,
        "rounds": args.rounds,
        "config": CONFIG,
        "rows": {row: {**ROWS[row], **result} for row, result in results.items()},
    }
    from sweeper.results.artifacts import write_json_atomic

    write_json_atomic(args.out, payload)
    print(f"\nwritten to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
