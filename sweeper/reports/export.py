"""A report's table in other formats, and two sweeps side by side.

``table`` is the terminal table of ``sweeper report``; ``markdown`` the same
numbers as a Markdown table (two decimals for scores, to paste into notes);
``csv`` and ``json`` carry full precision, for scripts. Every format holds
the same rows and columns.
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
    reruns_done,
    status_line,
)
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
        return f"{title}\n{format_table(frame)}"
    if fmt == "markdown":
        return to_markdown(frame)
    if fmt == "csv":
        return frame.to_csv(index=False).rstrip("\n")
    if fmt == "json":
        return to_json(frame, **meta)
    raise ValueError(f"unknown format {fmt!r}; expected one of {', '.join(FORMATS)}")


def config_scores(view: SweepView) -> pd.DataFrame:
    """One row per configuration: its parameters, Score, Std and Runs.

    From the leaderboard once its re-runs are done (Score: the mean over
    seeds); before, from the search (Score: the mean of the trials that drew
    those parameters, usually one)."""
    names = [p.name for p in view.space.hyperparameters]
    if reruns_done(view):
        board = leaderboard(view.search, view.reruns, view.space)
        return board[[*names, "Average", "Std", "Runs"]].rename(columns={"Average": "Score"})
    rows = [{**{n: t.params.get(n) for n in names}, "value": t.value}
            for t in completed(view.search)]  # fmt: skip
    frame = pd.DataFrame(rows, columns=[*names, "value"])
    if frame.empty:
        return pd.DataFrame(columns=[*names, "Score", "Std", "Runs"])
    grouped = frame.groupby(names, dropna=False)["value"]
    out = grouped.agg(Score="mean", Std="std", Runs="count").reset_index()
    return out.sort_values("Score", ascending=False).reset_index(drop=True)


def compare(first: SweepView, second: SweepView) -> pd.DataFrame:
    """Two sweeps side by side, one row per configuration, matched on the
    parameters both search (e.g. ``grid_dqn`` against ``grid_dqn_wind``)."""
    a, b = first.space.name, second.space.name
    if a == b:
        a, b = f"{a} (1)", f"{b} (2)"
    left, right = config_scores(first), config_scores(second)
    keys = [c for c in left.columns if c in right.columns and c not in ("Score", "Std", "Runs")]
    metrics = ["Score", "Std", "Runs"]
    left = left.rename(columns={m: f"{m} {a}" for m in metrics})
    right = right.rename(columns={m: f"{m} {b}" for m in metrics})
    if keys:
        merged = left.merge(right, on=keys, how="outer")
    else:  # nothing in common (different agents): one block after the other
        merged = pd.concat([left, right], ignore_index=True)
    merged[f"Score {b} - {a}"] = merged[f"Score {b}"] - merged[f"Score {a}"]
    merged = merged.sort_values([f"Score {a}", f"Score {b}"], ascending=False,
                                na_position="last")  # fmt: skip
    return merged.reset_index(drop=True)


def compare_title(first: SweepView, second: SweepView) -> str:
    return f"{status_line(first)}\n{status_line(second)}\n"
