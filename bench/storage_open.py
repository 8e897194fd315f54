"""What opening a sweep's journal costs, against reading it again through a study kept open.

    python bench/storage_open.py [--trials 400] [--rounds 5]

Builds a journal the way a sweep does: a `sweeper run` of the `random` agent
(three-episode trials, so that the journal, not training, is what is
measured) with as many trials as `random_dqn`, its heartbeat every 0.02 s so
that trials carry heartbeat records as long ones do. Then, on that journal,
times each of:

- a cold open: `open_storage` + `optuna.load_study` + `get_trials`, what
  every `Phase.open_study()` call cost when each call opened the storage anew
  (the driver's run record did two at every beat);
- a warm read: `get_trials` on a study opened once, which reads only what was
  appended since (what `Phase.open_study()` gives now: one study per phase and
  process, reused);
- a warm read after 20 more records were appended by another process's study;
- the driver's run record's beat (`finished_trials` of both phases), with its
  `Phase` objects made anew at each beat (so each opens its storage, as every
  beat did before the studies were kept) and with them kept.

Several rounds each, medians and the spread printed as a markdown table, and
written to results/bench/storage_open.json. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SPACE = """\
name: journal400
agent: random
sampler: random
trials: {trials}
seed: 3
budget: {{max_episodes: 3}}
eval_episodes: 1
leaderboard: {{top: 0}}
"""


def timed(work, rounds: int) -> list[float]:
    times = []
    for _ in range(rounds):
        start = time.perf_counter()
        work()
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=400)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()

    import optuna

    from sweeper.results.study import SEARCH, open_storage, study_name

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    root = Path(tempfile.mkdtemp(prefix="storage-open-"))
    (root / "space.yaml").write_text(SPACE.format(trials=args.trials))
    env = {**os.environ, "SWEEPER_HEARTBEAT_S": "0.02", "OMP_NUM_THREADS": "1"}
    start = time.perf_counter()
    subprocess.run([str(Path(sys.executable).parent / "sweeper"), "run", "space.yaml",
                    "--results", "results", "--workers", "2"], cwd=root, env=env, check=True,
                   capture_output=True)  # fmt: skip
    built = time.perf_counter() - start
    folder = root / "results" / "journal400"
    journal = folder / "journal.log"
    records = sum(1 for _ in journal.open())
    name = study_name("journal400", SEARCH)

    def cold() -> None:
        study = optuna.load_study(study_name=name, storage=open_storage(None, folder))
        assert len(study.get_trials(deepcopy=False)) >= args.trials

    kept = optuna.load_study(study_name=name, storage=open_storage(None, folder))
    kept.get_trials(deepcopy=False)
    writer = optuna.load_study(study_name=name, storage=open_storage(None, folder))

    def append_then_read() -> None:
        for k in range(20):  # records another study appends meanwhile, as heartbeats do
            writer.set_user_attr(f"bench{k}", time.time())
        start = time.perf_counter()
        kept.get_trials(deepcopy=False)
        reads.append(time.perf_counter() - start)

    from sweeper.run.driver import finished_trials
    from sweeper.run.phases import Phase
    from sweeper.space import load_space

    space = load_space(str(root / "space.yaml"))
    phases = [Phase(kind, space, folder) for kind in ("search", "reruns")]

    def beat_anew() -> None:  # each beat's phases made anew: a cold open each, as before
        finished_trials(*[Phase(p.kind, space, folder) for p in phases])

    reads: list[float] = []
    rows = {
        "cold open": timed(cold, args.rounds),
        "warm read": timed(lambda: kept.get_trials(deepcopy=False), args.rounds),
        "run record's beat (finished_trials), studies opened anew": timed(beat_anew, args.rounds),
        "run record's beat (finished_trials), studies kept": timed(
            lambda: finished_trials(*phases), args.rounds),
    }  # fmt: skip
    for _ in range(args.rounds):
        append_then_read()
    rows["warm read, 20 records appended"] = reads
    result = {
        "trials": args.trials, "journal_records": records,
        "journal_bytes": journal.stat().st_size, "built_s": built,
        "seconds": rows, "python": sys.version.split()[0], "optuna": optuna.__version__,
        "date": time.strftime("%Y-%m-%d %H:%M"), "cpus": os.cpu_count(),
    }  # fmt: skip
    out = ROOT / "results" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "storage_open.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"journal: {args.trials} trials, {records:,} records, "
          f"{journal.stat().st_size / 2**20:.1f} MiB (built in {built:.0f} s)")  # fmt: skip
    print("| read | median ms | min-max ms |\n| --- | --- | --- |")
    for what, times in rows.items():
        ms = [t * 1000 for t in times]
        print(f"| {what} | {statistics.median(ms):.1f} | {min(ms):.1f}-{max(ms):.1f} |")


if __name__ == "__main__":
    main()
