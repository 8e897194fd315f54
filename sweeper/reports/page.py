"""One self-contained HTML page per sweep: ``results/<sweep>/report.html``.

The page embeds its table and summary plots (PNG data URIs, inline CSS, no
scripts or fonts from elsewhere), so it opens offline and can be mailed
around; its per-trial links point at the pictures and folders beside it.
A small inline script marks ``<body data-images-loaded="N">`` once the
browser has decoded the pictures, which the tests read in headless Chromium.
"""

from __future__ import annotations

import base64
import html
import math
from pathlib import Path
from typing import Any

import pandas as pd
from optuna.trial import FrozenTrial

from sweeper.reports.export import format_cell
from sweeper.reports.plots import SUMMARY_PLOTS, PlotSet
from sweeper.reports.report import SweepView, readable, result_table, status_line, verdict
from sweeper.results import artifacts, layout
from sweeper.results.layout import PAGE
from sweeper.results.leaderboard import params_text, pareto_table
from sweeper.results.study import SEARCH

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1200px; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 2em; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th { background: #f2f2f2; } tr.solved td { background: #eaf7ea; }
tr.tied td:last-child { font-weight: bold; } p.verdict { max-width: 60em; }
td.text { text-align: left; } .status { color: #555; }
figure { display: inline-block; margin: 0.5em; } img { max-width: 100%; border: 1px solid #ddd; }
"""

SCRIPT = """
window.addEventListener("load", () => {
  const images = Array.from(document.images);
  const decoded = images.filter((img) => img.complete && img.naturalWidth > 0).length;
  document.body.dataset.imagesLoaded = String(decoded);
  document.body.dataset.images = String(images.length);
});
"""


def _table(frame: pd.DataFrame, table_id: str) -> str:
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in frame.columns)
    rows = []
    for record in frame.to_dict(orient="records"):
        # solved: the row's Average reaches the threshold; tied: not separated from rank 1
        marks = " solved" if record.get("Solved") is True else ""
        marks += " tied" if record.get("vs 1st") == "tied" else ""
        cells = []
        for column, value in record.items():
            kind = "text" if isinstance(value, str) else "num"
            cells.append(f'<td class="{kind}">{html.escape(format_cell(str(column), value))}</td>')
        rows.append(f'<tr class="row{marks}">{"".join(cells)}</tr>')
    return (f'<table id="{table_id}"><thead><tr>{head}</tr></thead>'
            f'<tbody>{"".join(rows)}</tbody></table>')  # fmt: skip


def _verdict(board: pd.DataFrame, view: SweepView) -> str:
    return "".join(f'<p class="verdict">{html.escape(line)}</p>'
                   for line in verdict(board, view))  # fmt: skip


def _image(path: Path) -> str:
    data = base64.b64encode(path.read_bytes()).decode()
    return (f'<figure><img src="data:image/png;base64,{data}" alt="{html.escape(path.stem)}">'
            f"<figcaption>{html.escape(path.name)}</figcaption></figure>")  # fmt: skip


def _trial_row(view: SweepView, trial: FrozenTrial) -> dict[str, Any]:
    picture = Path(layout.PLOTS_DIR) / layout.TRIALS_DIR[SEARCH] / f"{trial.number}.png"
    folder = Path(layout.TRIALS_DIR[SEARCH]) / str(trial.number)
    links = []
    if (view.folder / picture).exists():
        links.append(f'<a href="{picture.as_posix()}">curves</a>')
    if (view.folder / folder).exists():
        links.append(f'<a href="{folder.as_posix()}/">files</a>')
    value = trial.value if trial.value is not None and math.isfinite(trial.value) else None
    return {
        "#": trial.number,
        "trial": trial.user_attrs.get("label", ""),
        "state": trial.state.name.lower(),
        "score": "-" if value is None else f"{value:.2f}",
        "stop": trial.user_attrs.get("stop_reason", ""),
        "params": params_text(trial.params),
        "links": " ".join(links),
    }


def render_page(view: SweepView, plots: PlotSet) -> str:
    kind, frame = result_table(view)
    title = f"Sweep {view.space.name}"
    heading = ("Leaderboard: the top configurations re-trained over "
               f"{view.space.leaderboard_seeds} seeds" if kind == "leaderboard"
               else "Best search trials (single seed; no leaderboard yet)")  # fmt: skip
    figures = "".join(
        _image(plots.folder / name) for name in SUMMARY_PLOTS if (plots.folder / name).exists()
    )
    trial_rows = []
    for trial in sorted(view.search, key=lambda t: t.number):
        row = _trial_row(view, trial)
        cells = "".join(f'<td class="text">{html.escape(str(row[k]))}</td>'
                        for k in ("#", "trial", "state", "score", "stop", "params"))  # fmt: skip
        trial_rows.append(f'<tr class="trial">{cells}<td class="text">{row["links"]}</td></tr>')
    trials_head = "".join(f"<th>{h}</th>" for h in
                          ("#", "trial", "state", "score", "stop", "params", "links"))  # fmt: skip
    source = html.escape(view.space.source or "")
    front = ""
    if view.space.objectives:  # a multi-objective search: its Pareto front
        wanted = ", ".join(f"{n} ({d})" for n, d in view.space.objectives)
        front = (f"<h2>{html.escape(f'Pareto front of {wanted}')}</h2>\n"
                 + _table(pareto_table(view.search, view.space), "pareto"))  # fmt: skip
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{STYLE}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<p class="status">{html.escape(status_line(view))}</p>
<p class="status">{source}</p>
<h2>{html.escape(heading)}</h2>
{_table(readable(frame), kind)}
{_verdict(frame, view) if kind == "leaderboard" else ""}
{front}
<h2>Plots</h2>
{figures or "<p>No plots yet.</p>"}
<h2>All search trials</h2>
<table id="trials"><thead><tr>{trials_head}</tr></thead><tbody>{"".join(trial_rows)}</tbody></table>
<script>{SCRIPT}</script>
</body></html>
"""


def write_page(view: SweepView, plots: PlotSet, path: Path | None = None) -> Path:
    """The page, atomically, at ``path`` or ``<sweep>/report.html`` (never outside the
    results folder: ``artifacts.sweep_path``); Unwritable if the folder refuses it."""
    path = path or artifacts.sweep_path(view.folder, PAGE)
    page = render_page(view, plots).encode()
    with artifacts.writing(path.parent, "the page"):
        artifacts.write_file_atomic(path, page)
    return path
