"""Load on one shared PostgreSQL server: many `sweeper worker` processes, tiny trials.

    python bench/storage_load.py [--workers 16 32 64] [--trials-per-worker 8]
                                 [--max-connections 100]

For each worker count, a fresh server (Debian's PostgreSQL, as the tests start
it), a sweep made by `sweeper create` of the `random` agent with one-episode
trials (so that claiming, not training, is the load), then that many real
`sweeper worker` processes started at once. Each runs the product's own code;
the only addition is a wrapper here that times every call of the worker's
claim (`claim_batch`: waiting for the advisory lock, reading the study, asking
for trials) and writes the times to a file. Counted afterwards from the
storage: trials planned, finished, duplicated (a slot finished twice) and lost
(a slot never finished), failed trials, workers that exited non-zero;
connections to the database at peak (sampled from pg_stat_activity every
0.2 s); claims per second and the slowest claim. Prints a markdown table and
writes results/bench/storage_load.json. Not a test: it takes minutes and
every core.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

SPACE = """\
agent: random
sampler: random
trials: {trials}
seed: 3
budget: {{max_episodes: 1}}
eval_episodes: 1
leaderboard: {{top: 0}}
"""


def as_worker(times_file: str, argv: list[str]) -> int:
    """Run ``sweeper`` with ``argv``, timing each claim into ``times_file``."""
    import sweeper.run.worker as worker
    from sweeper.cli import main

    claim = worker.claim_batch
    times: list[tuple[float, float, int]] = []

    def timed(*args, **kwargs):
        start = time.time()
        claims = claim(*args, **kwargs)
        times.append((start, time.time() - start, len(claims)))
        return claims

    worker.claim_batch = timed
    try:
        return main(argv)
    finally:
        Path(times_file).write_text(json.dumps(times))


def one_count(workers: int, per_worker: int, max_connections: int, python: str) -> dict:
    import optuna
    from optuna.trial import TrialState

    from sweeper.results.study import read_storage
    from tests.postgres import start_server

    server = start_server(options=f"-c max_connections={max_connections}")
    root = Path(tempfile.mkdtemp(prefix="sweeper-load-"))
    try:
        name, planned = f"load{workers}", workers * per_worker
        space = root / f"{name}.yaml"
        space.write_text(SPACE.format(trials=planned))
        env = {**os.environ, "OMP_NUM_THREADS": "1", "SWEEPER_STORAGE": server.url}
        sweeper = str(Path(python).parent / "sweeper")
        subprocess.run([sweeper, "create", str(space), "--results", str(root / "results")],
                       env=env, check=True, capture_output=True)  # fmt: skip
        peak, refused, done = [0], [0], threading.Event()

        def sample() -> None:
            while not done.wait(0.2):
                try:
                    peak[0] = max(peak[0], server.connections())
                except Exception:  # the server refused the sampler too: it is full
                    refused[0] += 1

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        started = time.time()
        command = [python, __file__, "--as-worker", "{claims}", "worker", name, "--results",
                   str(root / "results")]  # fmt: skip
        processes = [
            subprocess.Popen(
                [part.format(claims=root / f"claims-{i}.json") for part in command],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
            )
            for i in range(workers)
        ]
        errors = [p.communicate()[1] for p in processes]
        wall = time.time() - started
        done.set()
        sampler.join()
        failed_workers = [e.strip().splitlines()[-1] for p, e in zip(processes, errors,
                          strict=True) if p.returncode != 0 and e.strip()]  # fmt: skip
        storage = read_storage(server.url, root)
        trials = optuna.load_study(study_name=name, storage=storage).get_trials()
        finished = [t.user_attrs["slot"] for t in trials if t.state == TrialState.COMPLETE]
        claims = []
        for path in root.glob("claims-*.json"):
            claims += [c for c in json.loads(path.read_text()) if c[2] > 0]
        durations = [c[1] for c in claims]
        span = max(c[0] + c[1] for c in claims) - min(c[0] for c in claims) if claims else 0
        return {
            "workers": workers,
            "planned": planned,
            "finished": len(set(finished)),
            "duplicated": len(finished) - len(set(finished)),
            "lost": planned - len(set(finished)),
            "failed_trials": sum(1 for t in trials if t.state == TrialState.FAIL),
            "workers_failed": len([p for p in processes if p.returncode != 0]),
            "worker_errors": sorted(set(failed_workers))[:3],
            "peak_connections": peak[0],
            "samples_refused": refused[0],
            "max_connections": max_connections,
            "claims": len(claims),
            "claims_per_s": len(claims) / span if span else 0.0,
            "median_claim_s": statistics.median(durations) if durations else None,
            "slowest_claim_s": max(durations) if durations else None,
            "wall_s": wall,
        }
    finally:
        server.stop()
        shutil.rmtree(root, ignore_errors=True)


def main() -> int:
    if len(sys.argv) > 2 and sys.argv[1] == "--as-worker":
        return as_worker(sys.argv[2], sys.argv[3:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, nargs="+", default=[16, 32, 64])
    parser.add_argument("--trials-per-worker", type=int, default=8)
    parser.add_argument(
        "--max-connections",
        type=int,
        default=100,
        help="the server's max_connections (default: PostgreSQL's own, 100)",
    )
    args = parser.parse_args()
    rows = [one_count(n, args.trials_per_worker, args.max_connections, sys.executable)
            for n in args.workers]  # fmt: skip
    print(
        "| workers | planned | finished | duplicated | lost | failed trials | workers failed "
        "| connections at peak (max) | claims/s | median claim | slowest claim | wall |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for r in rows:
        print(
            f"| {r['workers']} | {r['planned']} | {r['finished']} | {r['duplicated']} | "
            f"{r['lost']} | {r['failed_trials']} | {r['workers_failed']} | "
            f"{r['peak_connections']} ({r['max_connections']}) | {r['claims_per_s']:.1f} | "
            f"{r['median_claim_s'] or 0:.3f} s | {r['slowest_claim_s'] or 0:.2f} s | "
            f"{r['wall_s']:.0f} s |"
        )
        if r["samples_refused"]:
            print(f"  the server refused {r['samples_refused']} of the sampler's connections")
        for error in r["worker_errors"]:
            print(f"  a failed worker said: {error}")
    out = ROOT / "results" / "bench" / "storage_load.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(rows, indent=2))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
