"""Idle core-time of a finished sweep phase, from its trials' start and end times.

    python bench/idle.py results/tail_dqn [--phase search]

A worker is busy while it holds at least one trial (from the trial's claim to
its result told); idle otherwise, from the phase's first claim to its last
result. Prints, per worker, its busy and idle seconds and how long it idled at
the phase's tail (after its last trial, while others still trained), and the
totals in core-minutes. Workers are told apart by the ``worker`` each trial
records (host:pid); a worker that was replaced counts as a new one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def busy_spans(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The union of time spans, as disjoint spans in order."""
    merged: list[tuple[float, float]] = []
    for start, end in sorted(spans):
        if merged and start <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], end))
        else:
            merged.append((start, end))
    return merged


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--phase", default="search", choices=("search", "reruns"))
    args = parser.parse_args()
    import optuna

    from sweeper.results import artifacts
    from sweeper.results.study import open_storage, study_name

    record = artifacts.read_json(args.folder / "sweep.json")
    name = record["space"]["name"]
    study = optuna.load_study(study_name=study_name(name, args.phase),
                              storage=open_storage(None, args.folder))  # fmt: skip
    trials = [t for t in study.get_trials() if t.datetime_complete and "worker" in t.user_attrs]
    spans: dict[str, list[tuple[float, float]]] = {}
    for t in trials:
        spans.setdefault(t.user_attrs["worker"], []).append(
            (t.datetime_start.timestamp(), t.datetime_complete.timestamp())
        )
    start = min(s for worker in spans.values() for s, _ in worker)
    end = max(e for worker in spans.values() for _, e in worker)
    total_idle = total_tail = 0.0
    print(
        f"{name} {args.phase}: {len(trials)} trials, {end - start:.0f} s from first claim "
        f"to last result, {len(spans)} workers"
    )
    for worker, mine in sorted(spans.items()):
        busy = sum(e - s for s, e in busy_spans(mine))
        tail = end - max(e for _, e in mine)
        idle = (end - start) - busy
        total_idle, total_tail = total_idle + idle, total_tail + tail
        print(
            f"  {worker}: {len(mine)} trials, busy {busy:.0f} s, idle {idle:.0f} s "
            f"(of which {tail:.0f} s at the tail)"
        )
    print(f"idle core-time {total_idle / 60:.1f} core-minutes ({total_tail / 60:.1f} at the tail)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
