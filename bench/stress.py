"""Stress test: a sweep of many tiny trials while workers are killed at random.

Runs ``sweeper run`` on 200 tiny trials with 2 workers, SIGKILLs a random
worker process every few seconds (and the driver itself once, then runs the
same command again to resume), and then counts: trials finished, slots lost,
slots finished twice. Also feeds every malformed space of
``tests/bad_spaces/`` to ``sweeper plan`` and counts the clean refusals.
Writes ``results/bench/stress-seed<S>.json``; ``docs/RELIABILITY.md`` quotes it.

    python bench/stress.py [--trials 200] [--seed 0]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import optuna
from optuna.trial import TrialState

ROOT = Path(__file__).resolve().parent.parent
SWEEPER = str(Path(sys.executable).parent / "sweeper")
SPACE = """\
agent: dqn
sampler: random
trials: {trials}
seed: 13
budget: {{max_steps: 2000}}
eval_episodes: 2
fixed: {{buffer_size: 1000, learning_starts: 100, hidden_size: 16}}
params:
  lr: [0.001, 0.0005, 0.0001]
  batch_size: [32, 64]
  gamma: [0.99, 0.95]
leaderboard: {{top: 0}}
"""


def workers_of(driver: int) -> list[int]:
    try:
        children = Path(f"/proc/{driver}/task/{driver}/children").read_text().split()
    except OSError:
        return []
    found = []
    for child in children:
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            found.append(int(child))
    return found


def run(space: Path, results: Path, rng: random.Random, kill_driver_at: float,
        env: dict[str, str]) -> tuple[int, int, int]:  # fmt: skip
    """One ``sweeper run``; returns (its exit code, workers killed, 1 if the driver was)."""
    command = [SWEEPER, "run", str(space), "--results", str(results), "--side-by-side", "4"]
    log = open(results.parent / "sweeper.log", "a")  # noqa: SIM115 - closed with the run
    process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                               start_new_session=True)  # fmt: skip
    started, kills, driver_killed = time.monotonic(), 0, 0
    next_kill = started + rng.uniform(2, 6)
    while process.poll() is None:
        time.sleep(0.1)
        now = time.monotonic()
        if kill_driver_at and now - started > kill_driver_at:
            os.killpg(process.pid, signal.SIGKILL)  # the driver and all its workers
            process.wait()
            return -9, kills, 1
        if now >= next_kill:
            victims = workers_of(process.pid)
            if victims:
                os.kill(rng.choice(victims), signal.SIGKILL)
                kills += 1
            next_kill = now + rng.uniform(2, 6)
    return process.returncode, kills, driver_killed


def bad_inputs() -> tuple[int, int]:
    files = sorted((ROOT / "tests" / "bad_spaces").glob("*.yaml"))
    refused = 0
    for path in files:
        done = subprocess.run([SWEEPER, "plan", str(path)], capture_output=True, text=True)
        if done.returncode == 2 and done.stderr.count("\n") == 1 and not done.stdout:
            refused += 1
    return len(files), refused


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    work = Path(tempfile.mkdtemp(prefix="sweeper-stress-"))
    space = work / "stress.yaml"
    space.write_text(SPACE.format(trials=args.trials))
    results = work / "results"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    start = time.monotonic()
    runs, worker_kills, driver_kills = 0, 0, 0
    kill_driver_at = 30.0  # once, early; every later run goes to the end
    while True:
        code, kills, killed = run(space, results, rng, kill_driver_at, env)
        runs, worker_kills, driver_kills = runs + 1, worker_kills + kills, driver_kills + killed
        kill_driver_at = 0.0
        if code == 0:
            break
        if not killed:
            print(f"sweeper run exited {code}", file=sys.stderr)
            return 1
    wall = time.monotonic() - start

    storage = optuna.storages.JournalStorage(
        optuna.storages.journal.JournalFileBackend(str(results / "stress" / "journal.log"))
    )
    trials = optuna.load_study(study_name="stress", storage=storage).get_trials()
    complete = [t for t in trials if t.state == TrialState.COMPLETE]
    slots = collections.Counter(t.user_attrs["slot"] for t in complete)
    files, refused = bad_inputs()
    report = {
        "date": time.strftime("%Y-%m-%d"),
        "planned_trials": args.trials,
        "finished_trials": len(complete),
        "trials_lost": sum(1 for s in range(args.trials) if s not in slots),
        "duplicates": sum(n - 1 for n in slots.values() if n > 1),
        "failed_attempts": sum(1 for t in trials if t.state == TrialState.FAIL),
        "most_attempts_of_one_trial": max(t.user_attrs.get("attempt", 1) for t in trials),
        "worker_kills": worker_kills,
        "driver_kills": driver_kills,
        "sweeper_runs": runs,
        "wall_time_s": round(wall, 1),
        "bad_inputs_tried": files,
        "bad_inputs_refused_cleanly": refused,
    }
    out = ROOT / "results" / "bench" / f"stress-seed{args.seed}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))
    print(f"written to {out}")
    ok = report["trials_lost"] == 0 and report["duplicates"] == 0 and refused == files
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
