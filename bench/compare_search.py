"""Searches at equal compute: the best configuration found so far against the env steps spent.

For each sweep (run to the end, its leaderboard re-runs done), the search
trials are taken in the order they finished. After each, the env steps spent
so far (pruned trials' included) and the best full-budget trial so far by its
search score (a 100-episode greedy mean, one seed), with that
configuration's 5-seed average from the leaderboard where it was re-run.
Prints, per sweep, the trials and env steps it took to first finish a
configuration whose 5-seed average reaches ``--target`` (240: within noise of
Gülsøy's Configuration-3), and draws both curves for every sweep.

    python bench/compare_search.py asha_dqn asha_tpe_dqn [--results results]
        [--out docs/images/tpe_against_random.png] [--target 240]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def search_path(name: str, results: Path) -> dict:
    """The sweep's best-so-far path and when it first reached a target (see the module)."""
    from optuna.trial import TrialState

    from sweeper import api

    sweep = api.open_sweep(name, results)
    if sweep.table_kind != "leaderboard":
        raise SystemExit(f"compare_search: {name}: its leaderboard re-runs are not done")
    board = sweep.leaderboard()
    keys = [param.name for param in sweep.space.params]
    averages = {tuple(row[k] for k in keys): row["Average"] for _, row in board.iterrows()}
    done = [t for t in sweep.view.search if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    done.sort(key=lambda t: t.datetime_complete)
    steps, best = 0.0, math.nan
    best_score, path, firsts = -math.inf, [], []
    for count, trial in enumerate(done, start=1):
        steps += trial.user_attrs["steps"]
        point = tuple(trial.params[k] for k in keys)
        if trial.state == TrialState.COMPLETE:
            if trial.value > best_score:
                best_score, best = trial.value, averages.get(point, math.nan)
            if point in averages:  # re-run over 5 seeds
                firsts.append((count, steps, averages[point], trial))
        path.append((steps, best_score if best_score > -math.inf else math.nan, best))
    return {"name": name, "path": path, "firsts": firsts, "trials": len(done),
            "complete": sum(t.state == TrialState.COMPLETE for t in done)}  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sweeps", nargs="+")
    parser.add_argument("--results", type=Path, default=ROOT / "results")
    parser.add_argument("--out", type=Path,
                        default=ROOT / "docs" / "images" / "tpe_against_random.png")  # fmt: skip
    parser.add_argument("--target", type=float, default=240.0)
    args = parser.parse_args()
    from bench.figures import finish_returns, plt  # matplotlib, files only

    figure, axis = plt.subplots(figsize=(9, 5))
    print(f"| sweep | trials (to full budget) | env steps | first config averaging >= "
          f"{args.target:g} over 5 seeds: after trials, env steps | its average |")  # fmt: skip
    print("| --- | --- | --- | --- | --- |")
    for name in args.sweeps:
        found = search_path(name, args.results)
        steps = [s / 1e6 for s, _, _ in found["path"]]
        line = axis.step(steps, [b for _, b, _ in found["path"]], where="post",
                         label=f"{name}: best search score so far")[0]  # fmt: skip
        axis.plot(steps, [a for _, _, a in found["path"]], "o", markersize=3,
                  color=line.get_color(), label=f"{name}: its 5-seed average")  # fmt: skip
        hit = next((f for f in found["firsts"] if f[2] >= args.target), None)
        when = f"{hit[0]}, {hit[1] / 1e6:.1f}M" if hit else "never"
        average = f"{hit[2]:.2f} ({hit[3].user_attrs.get('label', hit[3].number)})" if hit else ""
        print(f"| `{name}` | {found['trials']} ({found['complete']}) | "
              f"{found['path'][-1][0] / 1e6:.1f}M | {when} | {average} |")  # fmt: skip
    axis.axhline(args.target, color="grey", linestyle=":", linewidth=0.8)
    finish_returns(figure, axis, args.out, xlabel="env steps spent by the search (millions)",
                   title="Best configuration found so far, at equal compute",
                   legend="lower right")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
