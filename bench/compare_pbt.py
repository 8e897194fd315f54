"""PBT against random search at equal compute: every member's final score beside every trial's.

A PBT population of N members trained M env steps each spends what N random
search trials of M steps spend (plus its rounds' short greedy evaluations).
For each PBT sweep (`pbt_dqn`, `pbt_dqn_keep`) and the random-search baseline
(`bench/random_dqn_32.yaml`: random_dqn's first 32 trials, whose slots are
population 0's starting members), prints the best, median and quartiles of
the final greedy means (each over the space's `eval_episodes`, the same
episodes for every member and trial), how many members ended above the
random-search trial they started as (same configuration, same seed), and the
best member's schedule; draws every score, sorted, one line per population.

    python bench/compare_pbt.py pbt_dqn pbt_dqn_keep --random random_dqn_32
        [--results results] [--out docs/images/pbt_against_random.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def random_trials(name: str, results: Path) -> dict[int, tuple[float, dict]]:
    """The random-search sweep's final scores and searched params, by slot."""
    from optuna.trial import TrialState

    from sweeper import api

    sweep = api.open_sweep(name, results)
    done = [t for t in sweep.view.search if t.state == TrialState.COMPLETE]
    return {t.user_attrs["slot"]: (t.value, t.params) for t in done}


def populations(name: str, results: Path) -> list[dict]:
    """Each finished population of a PBT sweep: its members' scores and lineage."""
    from sweeper import api
    from sweeper.reports.report import finished_populations

    sweep = api.open_sweep(name, results)
    found = []
    for trial, files, why in finished_populations(sweep.view):
        if files is None:
            raise SystemExit(f"compare_pbt: {name} trial {trial.number}: {why}")
        result, lineage = files
        found.append({"name": f"{name} #{trial.number}", "slot": trial.user_attrs["slot"],
                      "size": len(result["members"]), "result": result, "lineage": lineage,
                      "scores": [m["objective"] for m in result["members"]]})  # fmt: skip
    return sorted(found, key=lambda p: p["slot"])


def row(label: str, scores: list[float], beats: str) -> str:
    values = np.asarray(scores, dtype=np.float64)
    q1, median, q3 = np.percentile(values, [25, 50, 75])
    return (f"| {label} | {values.size} | {values.max():.2f} | {median:.2f} | {q1:.2f} to "
            f"{q3:.2f} | {np.mean(values >= 200):.0%} | {beats} |")  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweeps", nargs="+", help="PBT sweeps")
    parser.add_argument("--random", required=True, help="the random-search baseline sweep")
    parser.add_argument("--results", type=Path, default=ROOT / "results")
    parser.add_argument("--out", type=Path,
                        default=ROOT / "docs" / "images" / "pbt_against_random.png")  # fmt: skip
    args = parser.parse_args()
    from bench.figures import finish_returns, plt  # matplotlib, files only
    from sweeper.reports.export import to_markdown
    from sweeper.reports.report import schedule

    trials = random_trials(args.random, args.results)
    baseline = {slot: value for slot, (value, _) in trials.items()}
    figure, axis = plt.subplots(figsize=(9, 5))
    print("| sweep | members or trials | best | median | quartiles | solved (>= 200) | "
          "ended above the random trial it started as |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    ordered = sorted(baseline)
    print(row(f"`{args.random}` (random search)", [baseline[s] for s in ordered], "-"))
    axis.plot(range(1, len(ordered) + 1), sorted(baseline.values(), reverse=True), "k--",
              label=f"{args.random} (random search)")  # fmt: skip
    schedules = []
    for name in args.sweeps:
        for population in populations(name, args.results):
            size, scores = population["size"], population["scores"]
            paired = []
            for k, score in enumerate(scores):
                twin = trials.get(size * population["slot"] + k)
                if twin is None:
                    continue
                start = population["result"]["members"][k]["start"]
                if twin[1] != start:  # the pairing rule (README) broken: say so, compare nothing
                    raise SystemExit(f"compare_pbt: {population['name']} member {k} started "
                                     f"as {start}, its random twin is {twin[1]}")  # fmt: skip
                paired.append((score, twin[0]))
            beats = f"{sum(s > b for s, b in paired)} of {len(paired)}" if paired else "-"
            print(row(f"`{population['name']}`", scores, beats))
            axis.plot(range(1, size + 1), sorted(scores, reverse=True),
                      label=population["name"])  # fmt: skip
            best = population["result"]["best_member"]
            start = population["result"]["members"][best]["start"]
            schedules.append((population["name"], best, scores[best], start,
                              schedule(population["lineage"], best)))  # fmt: skip
    for name, best, score, start, table in schedules:
        print(f"\n{name}: best member {best} ({score:.2f}), started as {start}; "
              "its schedule:\n")  # fmt: skip
        print(to_markdown(table))
    axis.axhline(200, color="grey", linestyle=":", linewidth=0.8)
    finish_returns(figure, axis, args.out, xlabel="rank within its population or search",
                   title="Final greedy means: PBT populations against random search at "
                   "equal compute", legend="lower left")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
