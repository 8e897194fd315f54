"""The leaderboards of docs/REPRODUCTION.md read again with intervals (issue 33, item 3).

Finds every Markdown table there with a "Run 1-5" (or "5 runs") column, one
row a configuration and its five re-run scores, and prints for each row: the
mean of its runs, their IQM, a 95% Student's t interval of the mean, the
probability that a run of rank 1 beats a run of the row, the Welch 95%
interval of mean(rank 1) - mean(row) and "tied" (that interval holds 0) or
"behind". Every statistic is sweeper/results/intervals.py's. A table is named
by its sweep: a "`NAME`'s leaderboard" caption, else the first ``SPACE=NAME``
in the text since the table before it, else the section's first
``SPACE=NAME``; a second table of one sweep is NAME#2. A row whose documented
average or std is more than 0.01 from its runs' is flagged (the documents
average unrounded runs, so 0.01 is rounding). ``--compare`` sets one row
against another, from any two tables (alone, it prints only that).

    .venv/bin/python bench/reread_leaderboards.py [--doc docs/REPRODUCTION.md]
        [--only asha_dqn,random_dqn] [--compare tpe_dqn:1 random_dqn_100:1]
"""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sweeper.results.intervals import (  # noqa: E402
    difference_interval,
    interval,
    iqm,
    probability_of_improvement,
    separated,
)

RUN_COLUMNS = ("run 1-5", "5 runs")
ROUNDING = 0.0101  # two rounded runs' worth: a mean of rounded runs, rounded again
NUMBER = re.compile(r"-?\d+(?:\.\d+)?")


def cells(line: str) -> list[str]:
    return [cell.strip() for cell in line.strip().strip("|").split("|")]


def sweep_name(between: str, section: str) -> str | None:
    """The sweep a table belongs to (the rule in the module docstring)."""
    caption = re.findall(r"`([\w]+)`'s leaderboard", between)
    spaces = re.findall(r"SPACE=(\w+)", between) or re.findall(r"SPACE=(\w+)", section)
    return caption[-1] if caption else spaces[0] if spaces else None


def tables(text: str) -> list[dict]:
    """Every table with a runs column: its name, heading, caption and rows."""
    lines = text.splitlines()
    found, heading, section_start, after_table = [], "", 0, 0
    seen: dict[str, int] = {}
    i = 0
    while i < len(lines):
        if lines[i].startswith("#"):
            heading, section_start = lines[i].lstrip("#").strip(), i
        if not lines[i].startswith("|"):
            i += 1
            continue
        header = [cell.lower() for cell in cells(lines[i])]
        end = i
        while end < len(lines) and lines[end].startswith("|"):
            end += 1
        runs_col = next((header.index(c) for c in RUN_COLUMNS if c in header), None)
        if runs_col is not None:
            between = "\n".join(lines[after_table:i])
            name = sweep_name(between, "\n".join(lines[section_start:i])) or heading
            seen[name] = seen.get(name, 0) + 1
            paragraphs = [p for p in between.split("\n\n") if p.strip()]
            rows = []
            for line in lines[i + 2 : end]:
                row = cells(line)
                documented = [float(x) for x in NUMBER.findall(" ".join(row[runs_col + 1 :]))]
                rows.append(
                    {
                        "rank": row[0],
                        "runs": np.array([float(x) for x in row[runs_col].split(",")]),
                        "documented": documented[:2],  # average and std
                    }
                )
            found.append(
                {
                    "name": name if seen[name] == 1 else f"{name}#{seen[name]}",
                    "heading": heading,
                    "caption": " ".join(paragraphs[-1].split())[:100] if paragraphs else "",
                    "rows": rows,
                }
            )
        after_table = end
        i = end
    return found


def show(table: dict) -> None:
    print(f"== {table['name']}   (## {table['heading']})")
    if table["caption"]:
        print(f"   before it: {table['caption']}")
    print(
        f"   {'rank':>4} {'Average':>8} {'IQM':>8} {'95% CI':>18} {'P(1st>)':>7}"
        f" {'1st - row, 95% CI':>20}  vs 1st"
    )
    first = table["rows"][0]["runs"]
    for row in table["rows"]:
        runs = row["runs"]
        low, high = interval(runs)
        if row is table["rows"][0]:
            gap, p, verdict = "", "", "-"
        else:
            d_low, d_high = difference_interval(first, runs)
            gap = f"[{d_low:.2f}, {d_high:.2f}]"
            p = f"{probability_of_improvement(first, runs):.2f}"
            split = separated(first, runs)
            verdict = "tied" if not split else "behind" if d_low > 0 else "ahead"
        notes = []
        if row["documented"]:
            mean, std = runs.mean(), runs.std(ddof=1)
            if abs(row["documented"][0] - mean) > ROUNDING:
                notes.append(f"documented average {row['documented'][0]} != {mean:.2f}")
            if len(row["documented"]) > 1 and abs(row["documented"][1] - std) > ROUNDING:
                notes.append(f"documented std {row['documented'][1]} != {std:.2f}")
        print(
            f"   {row['rank']:>4} {runs.mean():8.2f} {iqm(runs):8.2f}"
            f" {f'[{low:.2f}, {high:.2f}]':>18} {p:>7} {gap:>20}  {verdict}"
            + ("   !! " + "; ".join(notes) if notes else "")
        )
    print()


def compare(found: list[dict], first: str, second: str) -> None:
    """One row against another, across tables: NAME:RANK NAME:RANK."""
    by_key = {f"{t['name']}:{row['rank']}": row["runs"] for t in found for row in t["rows"]}
    missing = [key for key in (first, second) if key not in by_key]
    if missing:
        raise SystemExit(
            f"reread_leaderboards: no row {', '.join(missing)}; rows: {', '.join(by_key)}"
        )
    a, b = by_key[first], by_key[second]
    low, high = difference_interval(a, b)
    split = separated(a, b)
    print(
        f"{first} ({a.mean():.2f}) - {second} ({b.mean():.2f}) = {a.mean() - b.mean():.2f},"
        f" 95% CI [{low:.2f}, {high:.2f}], P({first} better) ="
        f" {probability_of_improvement(a, b):.2f}: {'separated' if split else 'cannot tell'}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--doc", type=Path, default=ROOT / "docs" / "REPRODUCTION.md")
    parser.add_argument("--only", help="comma-separated table names (as printed)")
    parser.add_argument("--compare", nargs=2, action="append", metavar="NAME:RANK", default=[])
    args = parser.parse_args()
    # Welch's t against a row whose runs all agree (CartPole's 500s) warns, and is still right.
    warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
    found = tables(args.doc.read_text())
    # --compare alone prints the comparisons alone.
    wanted = set(args.only.split(",")) if args.only else set() if args.compare else None
    unknown = (wanted or set()) - {table["name"] for table in found}
    if unknown:
        raise SystemExit(f"reread_leaderboards: no table {', '.join(sorted(unknown))}")
    for table in found:
        if wanted is None or table["name"] in wanted:
            show(table)
    for first, second in args.compare:
        compare(found, first, second)
    return 0 if found else 1


if __name__ == "__main__":
    raise SystemExit(main())
