"""Diallo & Chupik's four grids side by side: each point's score without wind against with wind.

Reads the search trials of ``grid_dqn``, ``grid_dqn_wind``, ``grid_ddqn`` and
``grid_ddqn_wind`` from a results folder (each run to the end with ``make
sweep SPACE=...``), pairs the 16 points of each learner's two grids by their
hyperparameters, and draws one panel per learner: a point per configuration,
its greedy score without wind across, with wind up (one seed each, as the
search ran it), the diagonal where wind would cost nothing, and the
configuration the document found best (buffer 1e5, batch 256, gamma 0.999,
lr 1e-4: 266 and 219 for DQN, 261 and 217 for Double DQN) ringed. A learner
whose two sweeps are not both there gets a panel that says so. Prints the
paired table as Markdown.

    python bench/wind_grids.py [--results results] [--out docs/images/wind_grids.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

KEYS = ["buffer_size", "batch_size", "gamma", "lr"]
LEARNERS = {"DQN": ("grid_dqn", "grid_dqn_wind", (266, 219)),
            "Double DQN": ("grid_ddqn", "grid_ddqn_wind", (261, 217))}  # fmt: skip
DOCUMENT_BEST = (100_000, 256, 0.999, 1e-4)


def paired_scores(results: Path, calm: str, windy: str):
    """The two sweeps' search scores joined on the grid point, or None when either
    sweep is missing or unfinished."""
    import pandas as pd

    from sweeper import api

    tables = []
    for name, column in ((calm, "no wind"), (windy, "wind")):
        if not (results / name).is_dir():
            return None
        trials = api.open_sweep(name, results).trials()
        tables.append(trials[[*KEYS, "Score"]].rename(columns={"Score": column}))
    joined = pd.merge(*tables, on=KEYS, how="inner")
    return joined if len(joined) else None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=ROOT / "results")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "images" / "wind_grids.png")
    args = parser.parse_args()
    from bench.figures import plt, write  # matplotlib, files only

    figure, axes = plt.subplots(1, len(LEARNERS), figsize=(11, 5.2), sharex=True, sharey=True)
    for axis, (learner, (calm, windy, document)) in zip(axes, LEARNERS.items(), strict=True):
        axis.set_title(f"{learner}: {calm} against {windy}")
        axis.set_xlabel("greedy mean without wind (one seed)")
        joined = paired_scores(args.results, calm, windy)
        if joined is None:
            axis.text(0.5, 0.5, f"{calm} and {windy}\nnot both run to the end",
                      ha="center", va="center", transform=axis.transAxes)  # fmt: skip
            continue
        for lr, marker in ((1e-4, "o"), (1e-7, "s")):
            rows = joined[joined["lr"] == lr]
            axis.scatter(rows["no wind"], rows["wind"], marker=marker, label=f"lr {lr:g}")
        best = joined[(joined[KEYS] == dict(zip(KEYS, DOCUMENT_BEST, strict=True))).all(axis=1)]
        axis.scatter(best["no wind"], best["wind"], s=260, facecolors="none", edgecolors="black",
                     label="the document's best point")  # fmt: skip
        axis.scatter(*document, marker="*", s=200, color="gold", edgecolors="black",
                     label=f"the document's figures ({document[0]}, {document[1]})")  # fmt: skip
        print(f"\n{learner}\n\n| buffer | batch | gamma | lr | no wind | wind |")
        print("| --- | --- | --- | --- | --- | --- |")
        for row in joined.sort_values(KEYS).itertuples(index=False):
            print(f"| {row.buffer_size:g} | {row.batch_size} | {row.gamma} | {row.lr:g} | "
                  f"{row[4]:.2f} | {row[5]:.2f} |")  # fmt: skip
    for axis in axes:
        low, high = -700, 300
        axis.plot([low, high], [low, high], color="grey", linewidth=0.8, label="no cost of wind")
        axis.axhline(200, color="green", linewidth=0.6, linestyle=":")
        axis.axvline(200, color="green", linewidth=0.6, linestyle=":")
        axis.set_xlim(low, high)
        axis.set_ylim(low, high)
        axis.grid(alpha=0.3)
        if axis.collections:  # a panel with points
            axis.legend(loc="lower right", fontsize=8)
    axes[0].set_ylabel("greedy mean with wind (one seed)")
    figure.suptitle("Diallo & Chupik's 2^4 grids on LunarLander-v3: wind against no wind "
                    "(dotted: solved at 200)")  # fmt: skip
    write(figure, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
