"""How far a whole sweep's answer moves with its sweep seed (issue 35, item 3).

Takes sweeps run to the end (their leaderboard re-runs done), such as
``asha_dqn`` at several sweep seeds and ``asha_dqn_k3`` at two, and prints:

- per sweep: its sweep seed, seeds per trial (k), the env steps its search
  spent, its winner (the leaderboard's first row) with that row's 5-seed
  Average, 95% Student's t interval and IQM, and, where ``--pool`` holds the
  same configuration, the pool's 20-seed mean of it (the truth, near enough);
- how many configurations of each sweep's top five are in each other sweep's;
- where each sweep's winner went in the others: its rank there, or how often
  their search drew it and at which rung the pruner stopped it;
- the rank correlation (Spearman's) between a leaderboard row's search score
  and its re-runs' Average, with a bootstrap 95% interval over the rows, how
  far the search scores overstate the re-runs on average, and each row the
  pool also has, beside the pool's mean of it;
- for each k, the winners' Averages over sweep seeds (mean, t interval, Std),
  and the difference between two k (Welch's 95% interval; "cannot tell" when
  it holds 0), with each group's env steps.

Every statistic is ``sweeper/results/intervals.py``'s; the bootstrap is seeded.
``--save DIR`` writes what is read of each sweep (its seed, k, search env
steps, leaderboard rows and search trials) as ``DIR/<sweep>.json``; such a
file can be given in place of its folder, so the tables can be printed again
without the sweeps' results (docs/data/sweep_seeds/ holds those of
docs/STATISTICS.md).

    .venv/bin/python bench/sweep_seeds.py RESULTS/asha_dqn RESULTS/asha_dqn_seed2 ...
        [--pool docs/data/pool_dqn_leaderboard.csv] [--top 5] [--save DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sweeper.results.intervals import difference_interval, finite, interval, iqm  # noqa: E402

BOOTSTRAP_DRAWS = 10_000


@dataclasses.dataclass
class SweepAnswer:
    name: str
    seed: int
    k: int
    search_steps: int
    keys: list[str]  # the searched hyperparameters, in the space's order
    rows: list[dict]  # the leaderboard's rows, best first
    # each finished search trial: its values of ``keys``, "pruned" or "complete",
    # the env steps of each of its seeds and, of a pruned one, why it stopped
    # ("at 37,500 steps", "diverged": ``standing.stopped``)
    search: list[dict] = dataclasses.field(default_factory=list)

    def config(self, row: dict) -> tuple:
        return tuple(_plain(row[key]) for key in self.keys)

    def runs(self, row: dict) -> np.ndarray:
        return finite([row[c] for c in row if c.startswith("Run ")])


def _plain(value):
    """A hyperparameter's value as the same key in every sweep (numpy and floats' noise)."""
    if isinstance(value, (float, np.floating)):
        return float(f"{float(value):.6g}")
    if isinstance(value, np.integer):
        return int(value)
    return value


def read_sweep(path: Path) -> SweepAnswer:
    """A sweep's answer from its results folder, or from a record ``--save`` wrote."""
    if path.suffix == ".json":
        return SweepAnswer(**json.loads(path.read_text()))
    return read_folder(path)


def save_answer(answer: SweepAnswer, folder: Path) -> Path:
    """``answer`` as ``folder/<sweep>.json``, written atomically."""
    from sweeper.results.artifacts import write_json_atomic

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{answer.name}.json"
    write_json_atomic(path, dataclasses.asdict(answer))
    return path


def read_folder(folder: Path) -> SweepAnswer:
    from optuna.trial import TrialState

    from sweeper import api
    from sweeper.reports.export import to_json
    from sweeper.results.standing import run_steps, stopped

    sweep = api.open_sweep(folder.name, folder.parent)
    if sweep.table_kind != "leaderboard":
        raise SystemExit(f"sweep_seeds: {folder}: its leaderboard re-runs are not done")
    space = sweep.space
    keys = [param.name for param in space.params]
    # every finished search trial's env steps, the pruned ones' too (all k seeds'
    # of a trial of several); a trial cut off by a kill and retried counts once
    finished = [t for t in sweep.view.search
                if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]  # fmt: skip
    search = [{**{key: t.params[key] for key in keys}, "state": t.state.name.lower(),
               "steps": run_steps(t),
               "stopped": stopped(t) if t.state == TrialState.PRUNED else None}
              for t in finished]  # fmt: skip
    return SweepAnswer(
        name=folder.name,
        seed=space.seed,
        k=space.seeds_per_trial,
        search_steps=sum(int(t.user_attrs.get("steps") or 0) for t in finished),
        keys=keys,
        # as `sweeper report --format json` gives them (a NaN, a diverged run's score, as null)
        rows=json.loads(to_json(sweep.leaderboard()))["rows"],
        search=search,
    )


def fates(answer: SweepAnswer, config: tuple) -> str:
    """What ``answer``'s sweep did with ``config``: its leaderboard rank, else how
    often its search drew it and where the pruner stopped each draw."""
    for rank, row in enumerate(answer.rows, 1):
        if answer.config(row) == config:
            return f"rank {rank}, {answer.runs(row).mean():.2f}"
    drawn = [t for t in answer.search if answer.config(t) == config]
    if not drawn:
        return "not drawn"
    pruned = sorted((t for t in drawn if t["state"] == "pruned"), key=lambda t: t["steps"] or 0)
    parts = []
    if pruned:  # counted in the order of the rungs
        stops = Counter(t["stopped"] for t in pruned)
        parts.append("pruned " + ", ".join(f"{count} {why}" for why, count in stops.items()))
    if len(drawn) > len(pruned):
        parts.append(f"{len(drawn) - len(pruned)} finished outside the top {len(answer.rows)}")
    return f"drawn {len(drawn)}: " + ", ".join(parts)


def read_pool(path: Path | None, keys: list[str]) -> dict[tuple, np.ndarray]:
    if path is None:
        return {}
    import pandas as pd

    pool = pd.read_csv(path)
    if not set(keys) <= set(pool.columns):
        return {}
    runs = [c for c in pool.columns if c.startswith("Run ")]
    return {tuple(_plain(row[k]) for k in keys): row[runs].to_numpy(dtype=float)
            for _, row in pool.iterrows()}  # fmt: skip


def spearman(x: np.ndarray, y: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """Spearman's rho of the pairs and a percentile bootstrap 95% interval (pairs resampled)."""
    from scipy.stats import spearmanr

    rho = float(spearmanr(x, y).statistic)
    rng = np.random.default_rng(seed)
    draws = []
    for _ in range(BOOTSTRAP_DRAWS):
        pick = rng.integers(0, len(x), len(x))
        if np.unique(x[pick]).size > 1 and np.unique(y[pick]).size > 1:
            draws.append(spearmanr(x[pick], y[pick]).statistic)
    low, high = np.percentile(draws, [2.5, 97.5])
    return rho, float(low), float(high)


def describe(config: tuple, keys: list[str]) -> str:
    return " / ".join(f"{value:g}" if isinstance(value, float) else str(value)
                      for value in config) + f" ({' / '.join(keys)})"  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sweeps", nargs="+", type=Path,
                        help="sweep folders (results/<name>), or records --save wrote")  # fmt: skip
    parser.add_argument(
        "--pool",
        type=Path,
        default=ROOT / "docs/data/pool_dqn_leaderboard.csv",
        help="a leaderboard of many seeds a configuration (the truth)",
    )
    parser.add_argument("--top", type=int, default=5, help="the top rows compared (default 5)")
    parser.add_argument("--save", type=Path, help="write each sweep's answer here as <sweep>.json")
    args = parser.parse_args(argv)
    answers = [read_sweep(path) for path in args.sweeps]
    if args.save is not None:
        for answer in answers:
            print(f"saved {save_answer(answer, args.save)}", file=sys.stderr)
    keys = answers[0].keys
    if any(a.keys != keys for a in answers):
        raise SystemExit("sweep_seeds: the sweeps search different hyperparameters")
    pool = read_pool(args.pool, keys)

    print("## Each sweep's answer\n")
    print("| sweep | sweep seed | k | search env steps | winner | its Average [95% t CI] | IQM "
          "| search score | pool's 20-seed mean |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for a in answers:
        first = a.rows[0]
        runs = a.runs(first)
        low, high = interval(runs)
        truth = pool.get(a.config(first))
        told = f"{truth.mean():.2f} [{interval(truth)[0]:.2f}, {interval(truth)[1]:.2f}]" if (
            truth is not None) else "not in the pool"  # fmt: skip
        print(f"| `{a.name}` | {a.seed} | {a.k} | {a.search_steps / 1e6:.1f}M "
              f"| {describe(a.config(first), keys)} | {runs.mean():.2f} [{low:.2f}, {high:.2f}] "
              f"| {iqm(runs):.2f} | {first['Search']:.2f} | {told} |")  # fmt: skip

    print(f"\n## Top {args.top} shared (row: of its top {args.top}, how many are in the "
          f"column's)\n")  # fmt: skip
    tops = {a.name: {a.config(r) for r in a.rows[: args.top]} for a in answers}
    print("| | " + " | ".join(f"`{a.name}`" for a in answers) + " |")
    print("| --- |" + " --- |" * len(answers))
    for a in answers:
        cells = ["-" if a is b else str(len(tops[a.name] & tops[b.name])) for b in answers]
        print(f"| `{a.name}` | " + " | ".join(cells) + " |")
    everywhere = set.intersection(*tops.values())
    print(f"\nIn every sweep's top {args.top}: " + (
        "; ".join(describe(c, keys) for c in sorted(everywhere, key=str)) or "none"))  # fmt: skip

    print("\n## Where each sweep's winner went in the others\n")
    print("| winner of | configuration | " + " | ".join(f"`{a.name}`" for a in answers) + " |")
    print("| --- | --- |" + " --- |" * len(answers))
    for a in answers:
        config = a.config(a.rows[0])
        print(f"| `{a.name}` | {describe(config, keys)} | "
              + " | ".join(fates(b, config) for b in answers) + " |")  # fmt: skip

    print("\n## Search score against the re-runs' Average (Spearman's rho, bootstrap 95%)\n")
    print("| sweep | rows | rho [95%] | search minus Average, mean over the rows [95% t CI] |")
    print("| --- | --- | --- | --- |")
    by_k: dict[int, list[SweepAnswer]] = {}
    for a in answers:
        by_k.setdefault(a.k, []).append(a)
        x = np.array([r["Search"] for r in a.rows], dtype=float)
        y = np.array([r["Average"] for r in a.rows], dtype=float)
        scored = np.isfinite(x) & np.isfinite(y)  # a row whose re-runs all diverged has none
        left_out = f" ({(~scored).sum()} without a score left out)" if not scored.all() else ""
        x, y = x[scored], y[scored]
        rho, low, high = spearman(x, y)
        over = x - y  # how far a row's search score overstated its fresh seeds
        over_low, over_high = interval(over)
        print(f"| `{a.name}` | {len(x)}{left_out} | {rho:.2f} [{low:.2f}, {high:.2f}] "
              f"| {over.mean():+.2f} [{over_low:.2f}, {over_high:.2f}] |")  # fmt: skip

    print("\n## The rows the pool also has: search score, re-runs' Average, the pool's mean\n")
    print("| sweep | rank | configuration | search | Average | pool's 20-seed mean [95% t CI] |")
    print("| --- | --- | --- | --- | --- | --- |")
    for a in answers:
        for rank, row in enumerate(a.rows, 1):
            truth = pool.get(a.config(row))
            if truth is not None:
                low, high = interval(truth)
                print(f"| `{a.name}` | {rank} | {describe(a.config(row), keys)} "
                      f"| {row['Search']:.2f} | {a.runs(row).mean():.2f} "
                      f"| {truth.mean():.2f} [{low:.2f}, {high:.2f}] |")  # fmt: skip

    print("\n## The winners over sweep seeds, by k\n")
    print("| k | sweeps | search env steps, mean | winners' Averages | their mean [95% t CI] "
          "| Std over sweep seeds |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    winners = {}
    for k, group in sorted(by_k.items()):
        values = np.array([a.runs(a.rows[0]).mean() for a in group])
        winners[k] = values
        steps = np.mean([a.search_steps for a in group]) / 1e6
        if len(values) > 1:
            low, high = interval(values)
            told = f"{values.mean():.2f} [{low:.2f}, {high:.2f}] | {values.std(ddof=1):.2f}"
        else:
            told = f"{values.mean():.2f} (one sweep: no interval) | -"
        print(f"| {k} | {len(group)} | {steps:.1f}M | "
              + ", ".join(f"{v:.2f}" for v in values) + f" | {told} |")  # fmt: skip
    for first, second in itertools.combinations(sorted(winners), 2):
        low, high = difference_interval(winners[second], winners[first])
        if math.isnan(low):
            told = "no interval, so cannot tell (fewer than two sweeps a side)"
        else:
            told = f"[{low:.2f}, {high:.2f}] (Welch): " + (
                "cannot tell" if low <= 0 <= high else "separated")  # fmt: skip
        print(
            f"\nk={second} minus k={first}, the winners' Averages: "
            f"{winners[second].mean() - winners[first].mean():+.2f} {told}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
