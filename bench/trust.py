"""How far a leaderboard's answer can be trusted, measured on a ground-truth pool.

The pool is ``pool_dqn``: 8 configurations of Gülsøy's DQN space, each re-run
on 20 seeds at the full 600,000-step budget (``make sweep SPACE=pool_dqn``).
Each configuration's 20-seed mean stands in for its true mean. By resampling
its runs, without replacement, this measures (docs/STATISTICS.md):

- coverage: how often a 95% interval from k of a configuration's seeds holds
  its 20-seed mean, for each method of ``sweeper.results.intervals``
  (Student's t, the percentile bootstrap, which is what rliable's stratified
  bootstrap is on one task, and BCa), and of the IQM's percentile interval
  against the 20-seed IQM (rliable's headline);
- the winner's curse: how far the first row's mean of k seeds lies above the
  mean of its other seeds (which chose nothing), and where confirmation on k
  of those puts it;
- picking the best: how often fixed k seeds and a race (``racing.decide``, the
  product's own decision) pick the pool's best configuration, or one the pool
  itself cannot tell from it, and the re-runs each spends.

    .venv/bin/python bench/trust.py --results results   # the pool's folder
    .venv/bin/python bench/trust.py --pool pool.csv     # or its leaderboard.csv

Every draw comes from ``--seed``, so the same pool gives the same tables.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from sweeper.results import intervals, racing

LEVEL = intervals.CONFIDENCE
LABELS: dict[int, str] = {}  # conf -> "lr / gamma / batch / hidden", as the pool has them


def read_pool(args: argparse.Namespace) -> dict[int, np.ndarray]:
    """Each configuration's runs (by its Conf. number), from the pool's leaderboard."""
    if args.pool:
        board = pd.read_csv(args.pool)
    else:  # the runs finished so far: a pool still being built can be looked at
        from sweeper.reports.report import load_sweep
        from sweeper.results.layout import sweep_dir
        from sweeper.results.leaderboard import leaderboard

        view = load_sweep(sweep_dir(Path(args.results), "pool_dqn"))
        board = leaderboard(view.search, view.reruns, view.space)
    runs = [c for c in board.columns if str(c).startswith("Run ")]
    pool = {int(row["Conf."]): intervals.finite(row[runs].to_numpy(dtype=float))
            for _, row in board.iterrows()}  # fmt: skip
    names = [c for c in ("lr", "gamma", "batch_size", "hidden_size") if c in board.columns]
    LABELS.update({int(row["Conf."]): " / ".join(f"{row[n]:g}" for n in names)
                   for _, row in board.iterrows()})  # fmt: skip
    short = {c: len(r) for c, r in pool.items() if len(r) < len(runs)}
    if short:
        print(f"note: configurations with missing runs (conf: runs): {short}")
    return pool


def describe(pool: dict[int, np.ndarray]) -> pd.DataFrame:
    rows = []
    for conf, runs in pool.items():
        low, high = intervals.interval(runs)
        rows.append({"conf": conf, "lr / gamma / batch / hidden": LABELS.get(conf, ""),
                     "runs": len(runs), "mean": runs.mean(), "std": runs.std(ddof=1),
                     "IQM": intervals.iqm(runs), "95% CI": f"[{low:.1f}, {high:.1f}]",
                     "min": runs.min(), "max": runs.max()})  # fmt: skip
    return pd.DataFrame(rows).sort_values("mean", ascending=False)


def coverage(pool: dict[int, np.ndarray], seeds: int, draws: int,
             rng: np.random.Generator) -> pd.DataFrame:  # fmt: skip
    """The share of ``draws`` k-seed subsamples whose interval holds the pool's value:
    the whole pool's (``coverage``, which holds the k seeds too, so it errs high) and
    the held-out seeds' (``held out``, itself noisy, so it errs low)."""
    methods = [("mean", m) for m in intervals.METHODS] + [("iqm", "percentile")]
    measure = {"mean": np.mean, "iqm": intervals.iqm}
    rows = []
    for conf, runs in pool.items():
        hits = {key: [0, 0] for key in methods}
        widths = {key: [] for key in methods}
        for _ in range(draws):
            order = rng.permutation(runs)
            sample, held = order[:seeds], order[seeds:]
            for statistic, method in methods:
                low, high = intervals.interval(sample, method=method, statistic=statistic)
                whole, rest = measure[statistic](runs), measure[statistic](held)
                hits[(statistic, method)][0] += low <= whole <= high
                hits[(statistic, method)][1] += low <= rest <= high
                widths[(statistic, method)].append(high - low)
        for key in methods:
            rows.append({"conf": conf, "statistic": key[0], "method": key[1],
                         "coverage": hits[key][0] / draws, "held out": hits[key][1] / draws,
                         "width": np.mean(widths[key])})  # fmt: skip
    frame = pd.DataFrame(rows)
    return (
        frame.groupby(["statistic", "method"], sort=False)
        .agg(
            coverage=("coverage", "mean"),
            worst=("coverage", "min"),
            held_out=("held out", "mean"),
            width=("width", "mean"),
        )
        .reset_index()
    )


def winners_curse(pool: dict[int, np.ndarray], seeds: int, draws: int,
                  rng: np.random.Generator) -> dict[str, float]:  # fmt: skip
    """The first row's k-seed mean against the mean of its seeds that chose nothing
    (the other 20 - k, held out), and the mean of k of those: its confirmation."""
    selected, confirmed, held, right = [], [], [], 0
    best = max(pool, key=lambda c: pool[c].mean())
    for _ in range(draws):
        orders = {c: rng.permutation(runs) for c, runs in pool.items()}
        means = {c: order[:seeds].mean() for c, order in orders.items()}
        first = max(means, key=lambda c: (means[c], -c))
        selected.append(means[first])
        confirmed.append(orders[first][seeds : 2 * seeds].mean())
        held.append(orders[first][seeds:].mean())
        right += first == best
    gap, fresh = np.subtract(selected, held), np.subtract(confirmed, held)
    return {"selected - held out": gap.mean(), "selected - held out (sd)": gap.std(ddof=1),
            "confirmed - held out": fresh.mean(), "confirmed - held out (sd)": fresh.std(ddof=1),
            "first row is the pool's best": right / draws}  # fmt: skip


def pool_ties(pool: dict[int, np.ndarray]) -> set[int]:
    """The pool's best and the configurations its own 20 seeds cannot tell from it."""
    best = max(pool, key=lambda c: pool[c].mean())
    return {best} | {c for c in pool if c != best and not intervals.separated(pool[best], pool[c])}


def pick_fixed(orders: dict[int, np.ndarray], seeds: int) -> tuple[int, int]:
    means = {c: order[:seeds].mean() for c, order in orders.items()}
    return max(means, key=lambda c: (means[c], -c)), seeds * len(orders)


def pick_race(orders: dict[int, np.ndarray], first: int, step: int, max_seeds: int,
              confidence: float) -> tuple[int, int]:  # fmt: skip
    """The race of ``sweeper.results.racing`` on the pool: its pick and its runs."""
    racers, had, spent = sorted(orders), first, first * len(orders)
    while True:
        now = racing.decide({c: orders[c][:had] for c in racers}, racers, had, max_seeds,
                            confidence)  # fmt: skip
        if now.stop is not None:
            return now.leader, spent
        racers = list(now.racing)
        more = min(had + step, max_seeds) - had
        had += more
        spent += more * len(racers)


def picking(pool: dict[int, np.ndarray], draws: int, rng: np.random.Generator,
            max_seeds: int) -> pd.DataFrame:  # fmt: skip
    best, ties = max(pool, key=lambda c: pool[c].mean()), pool_ties(pool)
    strategies = {f"fixed {k}": (lambda o, k=k: pick_fixed(o, k)) for k in (3, 5, 6, 8, 10)}
    for confidence in (0.95, 0.8):
        strategies[f"race 5+5..{max_seeds} at {confidence:.0%}"] = (
            lambda o, c=confidence: pick_race(o, 5, 5, max_seeds, c))  # fmt: skip
    strategies[f"race 3+2..{max_seeds} at 80%"] = lambda o: pick_race(o, 3, 2, max_seeds, 0.8)
    rows = []
    for name, pick in strategies.items():
        found, tied, spent = 0, 0, []
        draw_rng = np.random.default_rng(rng.integers(2**32))  # each strategy: its own draws
        for _ in range(draws):
            orders = {c: draw_rng.permutation(runs) for c, runs in pool.items()}
            chosen, runs = pick(orders)
            found += chosen == best
            tied += chosen in ties
            spent.append(runs)
        rows.append({"strategy": name, "picks the best": found / draws,
                     "picks one tied with it": tied / draws, "re-runs (mean)": np.mean(spent),
                     "re-runs (min-max)": f"{min(spent)}-{max(spent)}"})  # fmt: skip
    return pd.DataFrame(rows)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--results", default="results", help="the folder holding pool_dqn")
    parser.add_argument("--pool", help="a leaderboard.csv instead (its Run columns)")
    parser.add_argument("--draws", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    pool = read_pool(args)
    began = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    size = min(len(r) for r in pool.values())
    print(f"pool: {len(pool)} configurations, {size}+ seeds each")
    print(describe(pool).to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    ties = pool_ties(pool)
    print(f"the pool's best and those its own seeds cannot tell from it: {sorted(ties)}\n")
    for seeds in (k for k in (5, 10) if k < size):
        print(f"coverage of the {size}-seed value by {LEVEL:.0%} intervals from {seeds} seeds "
              f"({args.draws} draws per configuration, without replacement):")  # fmt: skip
        table = coverage(pool, seeds, args.draws, rng)
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}") + "\n")
    for seeds in (k for k in (3, 5, 8) if 2 * k <= size):
        print(f"the winner's curse, {seeds} seeds per configuration ({args.draws * 5} draws):")
        for key, value in winners_curse(pool, seeds, args.draws * 5, rng).items():
            print(f"  {key}: {value:.3f}")
    max_seeds = size // 2 + size // 4  # a race may not use up the pool it is judged on
    print(f"\npicking the best ({args.draws * 5} draws; a race goes up to {max_seeds} seeds):")
    print(picking(pool, args.draws * 5, rng, max_seeds).to_string(
        index=False, float_format=lambda v: f"{v:.3f}"))  # fmt: skip
    print(f"\n{time.perf_counter() - began:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
