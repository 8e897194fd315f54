"""Which sampler finds better configurations here, over several sweep seeds.

Runs ``bench/samplers_cartpole.yaml`` (DQN on CartPole-v1, four numeric
hyperparameters, 24 trials of at most 60,000 env steps, the best re-run on 5
fresh seeds) once per sampler (random, TPE, CMA-ES, GP, QMC) and sweep seed,
every sweep with the same workers and trials side by side, so every sampler
spends the same budget of trials. A sweep already run is resumed (so the
benchmark can be stopped and run again). For each sampler, over its sweep seeds:

- the answer: the 5-seed average of the configuration its search ranked first,
  the mean over sweep seeds with a 95% Student's t interval;
- the env steps its search spent (pruned and stopped trials included, in the
  order they finished) before a trial first scored the env's threshold (475)
  by its single-seed greedy evaluation;
- each difference from random search, with Welch's 95% interval: "real" when it
  excludes 0, else "within noise".

It draws the best search score so far against env steps, the median over sweep
seeds with the range between the lowest and highest as a band.

Each finished sweep's figures are kept as ``<records>/<sampler>_<seed>.json``
(default docs/data/samplers, committed), and a sweep with a record is not run
again: the 15 sweeps can be spread over several sittings, even on machines
that do not keep ``results/``. A quick check (``--trials``) keeps its records
under its results folder instead.

    python bench/samplers.py [--samplers random,tpe,cmaes,gp,qmc] [--seeds 1,2,3]
        [--side-by-side 4] [--workers 2] [--results results/bench/samplers]
        [--records docs/data/samplers] [--out docs/images/samplers.png]
        [--trials 3 --steps 2000: a quick check]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sweeper import api  # noqa: E402
from sweeper.results import intervals  # noqa: E402
from sweeper.results.artifacts import DamagedFile, read_json, write_json_atomic  # noqa: E402
from sweeper.space import read_document  # noqa: E402

SPACE = ROOT / "bench" / "samplers_cartpole.yaml"
SAMPLERS = ("random", "tpe", "cmaes", "gp", "qmc")


def sweep_of(sampler: str, seed: int, args: argparse.Namespace) -> api.Sweep:
    """The benchmark's sweep of ``sampler`` at sweep seed ``seed``, run or resumed."""
    document = {**read_document(SPACE), "sampler": sampler, "seed": seed,
                "name": f"samplers_{sampler}_{seed}"}  # fmt: skip
    if args.trials is not None:  # a quick check of the benchmark itself
        document["trials"] = args.trials
        document["budget"] = {**document["budget"], "max_steps": args.steps}
    return api.run(api.load(document), args.results, workers=args.workers,
                   side_by_side=args.side_by_side, plots=False)  # fmt: skip


def search_path(sweep: api.Sweep) -> tuple[list[tuple[float, float | None]], float | None]:
    """The best search score so far after each finished trial, against the env steps
    spent, and the env steps spent when a trial first scored the threshold."""
    from optuna.trial import TrialState

    threshold = sweep.space.solved_threshold
    done = [t for t in sweep.view.search if t.state in (TrialState.COMPLETE, TrialState.PRUNED)]
    done.sort(key=lambda t: t.datetime_complete)
    steps, best, path, reached = 0.0, -math.inf, [], None
    for trial in done:
        steps += trial.user_attrs["steps"]
        if trial.state == TrialState.COMPLETE:
            best = max(best, trial.value)
            if reached is None and threshold is not None and trial.value >= threshold:
                reached = steps
        path.append((steps, best if best > -math.inf else None))  # None: no score yet
    return path, reached


def found_by(sampler: str, seed: int, args: argparse.Namespace) -> dict:
    """The figures of ``sampler``'s sweep at ``seed``: its record if one is kept, else
    from the sweep, run or resumed, and then recorded (``seconds``: the sitting that
    finished it)."""
    record = args.records / f"{sampler}_{seed}.json"
    if record.exists():
        number, maybe = (int, float), (int, float, type(None))
        return read_json(record, (dict, {"answer": number, "path": (list,), "reached": maybe,
                                         "seconds": number}))  # fmt: skip
    start = time.perf_counter()
    sweep = sweep_of(sampler, seed, args)
    path, reached = search_path(sweep)
    answer = float(sweep.leaderboard()["Average"].iloc[0])
    figures = {"sampler": sampler, "seed": seed, "answer": answer, "path": path,
               "reached": reached, "seconds": time.perf_counter() - start,
               "finished": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
               "machine": f"{platform.node()}, {os.cpu_count()} cores",
               "commit": _commit()}  # fmt: skip
    write_json_atomic(record, figures)
    return figures


def _commit() -> str | None:
    """The checkout's commit, None outside a git checkout."""
    done = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=False)  # fmt: skip
    return done.stdout.strip() or None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samplers", default=",".join(SAMPLERS))
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--side-by-side", type=int, default=4)
    parser.add_argument("--results", type=Path, default=ROOT / "results" / "bench" / "samplers")
    parser.add_argument("--records", type=Path,
                        help="where each finished sweep's figures are kept (default "
                             "docs/data/samplers; a quick check's: <results>/records)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "samplers.png")
    parser.add_argument("--trials", type=int, help="a quick check: this many trials a sweep")
    parser.add_argument("--steps", type=int, default=2000, help="with --trials: steps a trial")
    args = parser.parse_args()
    if args.records is None:
        quick = args.trials is not None
        args.records = args.results / "records" if quick else ROOT / "docs" / "data" / "samplers"
    samplers = args.samplers.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    found: dict[str, list[dict]] = {}
    for sampler in samplers:
        for seed in seeds:
            try:
                run = found_by(sampler, seed, args)
            except DamagedFile as error:
                print(f"samplers: error: {error}", file=sys.stderr)
                return 2
            found.setdefault(sampler, []).append(run)
            reached = run["reached"]
            when = "never" if reached is None else f"after {reached:,.0f} env steps"
            print(
                f"{sampler} seed {seed}: its first's 5-seed average {run['answer']:.2f}, "
                f"a trial at the threshold {when}, {run['seconds']:.0f} s",
                flush=True,
            )
    report(found, seeds)
    plot(found, args.out)
    return 0


def report(found: dict[str, list[dict]], seeds: list[int]) -> None:
    print(
        f"\n| sampler | answer's 5-seed average, mean over {len(seeds)} sweep seeds [95% CI] | "
        "each sweep seed | env steps to a trial at the threshold (each) | vs random |"
    )
    print("| --- | --- | --- | --- | --- |")
    base = [run["answer"] for run in found.get("random", [])]
    for sampler, runs in found.items():
        answers = [run["answer"] for run in runs]
        low, high = intervals.interval(answers)
        steps = ", ".join("never" if r["reached"] is None else f"{r['reached'] / 1e3:,.0f}k"
                          for r in runs)  # fmt: skip
        versus = "-"
        if sampler != "random" and base:
            a, b = intervals.difference_interval(answers, base)
            gap = float(np.mean(answers) - np.mean(base))
            verdict = "real" if intervals.separated(answers, base) else "within noise"
            versus = f"{gap:+.2f} [{a:.2f}, {b:.2f}]: {verdict}"
        print(
            f"| {sampler} | {np.mean(answers):.2f} [{low:.2f}, {high:.2f}] | "
            f"{', '.join(f'{x:.1f}' for x in answers)} | {steps} | {versus} |"
        )


def plot(found: dict[str, list[dict]], out: Path) -> None:
    from bench.figures import finish_returns, plt

    figure, axis = plt.subplots(figsize=(9, 5))
    for sampler, runs in found.items():
        top = max(run["path"][-1][0] for run in runs)
        grid = np.linspace(0, top, 200)
        curves = []
        for run in runs:
            steps, best = zip(*run["path"], strict=True)
            at = np.searchsorted(steps, grid, side="right") - 1
            curves.append([best[i] if i >= 0 else math.nan for i in at])
        curves = np.asarray(curves, dtype=float)
        with warnings.catch_warnings():  # before every sweep's first trial: no value yet
            warnings.simplefilter("ignore", RuntimeWarning)
            middle, low, high = (np.nanmedian(curves, axis=0), np.nanmin(curves, axis=0),
                                 np.nanmax(curves, axis=0))  # fmt: skip
        line = axis.plot(grid / 1e6, middle, label=f"{sampler} (median of {len(runs)})")[0]
        axis.fill_between(grid / 1e6, low, high, color=line.get_color(), alpha=0.15)
    finish_returns(figure, axis, out, xlabel="env steps spent by the search (millions)",
                   title="Best search score so far, over sweep seeds (band: lowest to highest)",
                   legend="lower right")  # fmt: skip


if __name__ == "__main__":
    sys.exit(main())
