"""A report's table in other formats, and two sweeps side by side.

``table`` is the terminal table of ``sweeper report``; ``markdown`` the same
numbers as a Markdown table (two decimals for scores, to paste into notes);
``csv`` and ``json`` carry full precision, for scripts. Every format holds
the same rows and numbers; the two a person reads put each interval in one
cell (``report.readable``), the two for scripts give its ends as columns.
"""

from __future__ import annotations

import json
import math
from typing import Any

import pandas as pd

from sweeper.reports.report import (
    SweepView,
    format_table,
    is_score_column,
    readable,
    reruns_done,
    status_line,
)
from sweeper.results import intervals
from sweeper.results.intervals import finite
from sweeper.results.leaderboard import completed, leaderboard

FORMATS = ("table", "markdown", "csv", "json")


def format_cell(column: str, value: Any) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    if isinstance(value, float):
        return f"{value:.2f}" if is_score_column(column) else f"{value:g}"
    return str(value).replace("|", "\\|")


def to_markdown(frame: pd.DataFrame) -> str:
    columns = [str(c) for c in frame.columns]
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for row in frame.itertuples(index=False):
        lines.append("| " + " | ".join(format_cell(c, v) for c, v in zip(columns, row, strict=True))
                     + " |")  # fmt: skip
    return "\n".join(lines)


def to_json(frame: pd.DataFrame, **meta: Any) -> str:
    rows = json.loads(frame.to_json(orient="records", double_precision=15))
    return json.dumps({**meta, "columns": [str(c) for c in frame.columns], "rows": rows},
                      indent=2)  # fmt: skip


def render(frame: pd.DataFrame, fmt: str, *, title: str, **meta: Any) -> str:
    """``frame`` in format ``fmt``; ``title`` heads the terminal table only."""
    if fmt == "table":
        return f"{title}\n{format_table(readable(frame))}"
    if fmt == "markdown":
        return to_markdown(readable(frame))
    if fmt == "csv":
        return frame.to_csv(index=False).rstrip("\n")
    if fmt == "json":
        return to_json(frame, **meta)
    raise ValueError(f"unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")


METRICS = ("Score", "Std", "Runs", "runs")  # "runs": each configuration's scores, a list


def config_scores(view: SweepView) -> pd.DataFrame:
    """One row per configuration, best first: its parameters, Score, Std, Runs and
    ``runs`` (its scores).

    From the leaderboard once its re-runs are done (Score: the mean over
    seeds); before, from the search (Score: the mean of the trials that drew
    those parameters, usually one)."""
    names = [p.name for p in view.space.hyperparameters]
    if reruns_done(view):
        board = leaderboard(view.search, view.reruns, view.space)
        run_columns = [c for c in board.columns if str(c).startswith("Run ")]
        out = board[[*names, "Average", "Std", "Runs"]].rename(columns={"Average": "Score"})
        out["runs"] = [list(finite(row)) for row in board[run_columns].to_numpy(dtype=float)]
        return out
    rows = [{**{n: t.params.get(n) for n in names}, "value": t.value}
            for t in completed(view.search)]  # fmt: skip
    frame = pd.DataFrame(rows, columns=[*names, "value"])
    if frame.empty:
        return pd.DataFrame(columns=[*names, *METRICS])
    grouped = frame.groupby(names, dropna=False)["value"]
    out = grouped.agg(Score="mean", Std="std", Runs="count", runs=list).reset_index()
    return out.sort_values("Score", ascending=False).reset_index(drop=True)


def compare(first: SweepView, second: SweepView) -> pd.DataFrame:
    """Two sweeps side by side, one row per configuration, matched on the
    parameters both search (e.g. ``grid_dqn`` against ``grid_dqn_wind``), with
    the difference of their scores, its 95% interval (Welch's t) and the
    probability that a run of the second beats a run of the first."""
    a, b = _names(first, second)
    left, right = config_scores(first), config_scores(second)
    keys = [c for c in left.columns if c in right.columns and c not in METRICS]
    left = left.rename(columns={m: f"{m} {a}" for m in METRICS})
    right = right.rename(columns={m: f"{m} {b}" for m in METRICS})
    if keys:
        merged = left.merge(right, on=keys, how="outer")
    else:  # nothing in common (different agents): one block after the other
        merged = pd.concat([left, right], ignore_index=True)
    gap = f"Score {b} - {a}"
    merged[gap] = merged[f"Score {b}"] - merged[f"Score {a}"]
    pairs = [(_runs(x), _runs(y)) for x, y in zip(merged[f"runs {a}"], merged[f"runs {b}"],
                                                    strict=True)]  # fmt: skip
    spans = [intervals.difference_interval(y, x) for x, y in pairs]  # of the difference
    merged["CI low"], merged["CI high"] = [lo for lo, _ in spans], [hi for _, hi in spans]
    merged[f"P({b} better)"] = [intervals.probability_of_improvement(y, x) for x, y in pairs]
    merged = merged.drop(columns=[f"runs {a}", f"runs {b}"])
    merged = merged.sort_values([f"Score {a}", f"Score {b}"], ascending=False,
                                na_position="last")  # fmt: skip
    return merged.reset_index(drop=True)


def _names(first: SweepView, second: SweepView) -> tuple[str, str]:
    a, b = first.space.name, second.space.name
    return (f"{a} (1)", f"{b} (2)") if a == b else (a, b)


def _runs(value: Any) -> list[float]:
    """A configuration's scores, or none for a configuration only one sweep has."""
    return value if isinstance(value, list) else []


def winners(first: SweepView, second: SweepView) -> str:
    """The two sweeps' first configurations set against each other, in words."""
    a, b = _names(first, second)
    best = [config_scores(view) for view in (first, second)]
    if any(frame.empty for frame in best):
        return "winners: one sweep has no finished configuration yet"
    x, y = (_runs(frame["runs"][0]) for frame in best)
    low, high = intervals.difference_interval(y, x)
    level = f"{intervals.CONFIDENCE:.0%}"
    span = "too few runs for an interval" if math.isnan(low) else (
        f"{level} CI [{low:.2f}, {high:.2f}], "
        + ("separated" if low > 0 or high < 0 else "not separated"))  # fmt: skip
    return (f"winners: {b}'s first ({best[1]['Score'][0]:.2f}) - {a}'s first "
            f"({best[0]['Score'][0]:.2f}) = {best[1]['Score'][0] - best[0]['Score'][0]:.2f}, "
            f"{span}; P({b}'s run beats {a}'s) = "
            f"{intervals.probability_of_improvement(y, x):.2f}")  # fmt: skip


def compare_title(first: SweepView, second: SweepView) -> str:
    return f"{status_line(first)}\n{status_line(second)}\n{winners(first, second)}\n"
