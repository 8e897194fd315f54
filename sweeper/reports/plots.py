"""The pictures a sweep leaves: matplotlib PNGs under ``results/<sweep>/plots/``.

    trials/<n>.png      one search trial: reward per episode, its 100-episode
                        moving average and the solved line; the TD loss below
                        (Gülsøy's figures 3-20)
    reruns/<n>.png      the same for one leaderboard re-run
    leaderboard.png     each configuration's run scores, their mean with its 95%
                        interval and their IQM; orange where not separated from rank 1
    top_curves.png      the moving averages of the best trials, overlaid
    rerun_curves.png    each leaderboard configuration's re-runs: the IQM over seeds
                        of their moving averages, with a 95% bootstrap band
    param_effects.png   the objective against each hyperparameter's values
    history.png         Optuna's optimisation history
    importances.png     Optuna's parameter importances (fANOVA)
    checkpoints.png     with a pruner: each trial's greedy evaluations against env
                        steps, a cross where the pruner stopped it
    lineage.png         a PBT sweep: each population's members, their round scores
                        and hyperparameters against env steps, a cross at each copy

``sweeper plot SWEEP`` makes them and ``sweeper run`` makes them at its end.
Per-trial pictures are redrawn only when their trial is newer. To add a
summary plot, write ``(view, path) -> str | None`` (None: drawn; a string:
why it was skipped) and add it to ``SUMMARY_PLOTS``. Every picture's path
comes from ``picture_path``, never outside the results folder, and a folder
that cannot take them is one line (``artifacts.Unwritable``).
"""

from __future__ import annotations

import functools
import itertools
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np
import optuna
from optuna.trial import TrialState

from sweeper.reports.report import SweepView, finished_populations
from sweeper.results import artifacts, intervals, layout, pareto, racing, trial_files
from sweeper.results.leaderboard import completed, leaderboard, params_text
from sweeper.results.standing import stopped
from sweeper.results.study import RERUNS, SEARCH

if TYPE_CHECKING:
    import matplotlib.pyplot as plt

WINDOW = 100
DPI = 100


@functools.cache
def pyplot() -> ModuleType:
    """matplotlib's pyplot on its file-only backend (no display needed), imported
    on first use: it takes about a second, which a command that draws nothing
    (``sweeper worker``, ``plan``, ``--help``) should not pay."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot

    return matplotlib.pyplot


@dataclass
class PlotSet:
    folder: Path
    written: list[Path] = field(default_factory=list)
    kept: int = 0  # per-trial pictures already up to date
    skipped: dict[str, str] = field(default_factory=dict)  # plot name -> why


def moving_average(values: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """Mean of the last ``window`` values at each point (fewer at the start).

    >>> moving_average(np.array([1.0, 3.0, 5.0]), window=2).tolist()
    [1.0, 2.0, 4.0]
    """
    values = np.asarray(values, dtype=np.float64)
    sums = np.cumsum(np.insert(values, 0, 0.0))
    ends = np.arange(1, len(values) + 1)
    starts = np.maximum(0, ends - window)
    return (sums[ends] - sums[starts]) / (ends - starts)


def picture_path(view: SweepView, *parts: str) -> Path:
    """``<sweep>/plots/<parts>``, never outside the results folder (``artifacts.sweep_path``)."""
    return artifacts.sweep_path(view.folder, layout.PLOTS_DIR, *parts)


def save_figure(fig: plt.Figure, path: Path) -> None:
    """Atomically: a reader never sees half a picture, and a failed write leaves none."""
    tmp = path.with_name(f".{path.name}.tmp.png")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(tmp, dpi=DPI)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    finally:
        pyplot().close(fig)


def _solved_line(ax: plt.Axes, threshold: float | None) -> None:
    if threshold is not None:
        ax.axhline(threshold, color="tab:green", linestyle="--", linewidth=1,
                   label=f"solved ({threshold:g})")  # fmt: skip


def plot_trial(trial_folder: Path, path: Path, title: str, threshold: float | None) -> None:
    """Reward per episode with its moving average, and the loss curve under it; a
    trial of several seeds, each seed's in its own colour."""
    seeds = trial_files.seed_dirs(trial_folder)
    fig, (top, bottom) = pyplot().subplots(2, 1, figsize=(8, 6), sharex=True,
                                      gridspec_kw={"height_ratios": [3, 2]})  # fmt: skip
    learned = False
    for index, folder in enumerate(seeds or [trial_folder]):
        scores, losses = trial_files.read_training(folder)
        color = f"C{index}" if seeds else "tab:blue"
        name = f"seed {index}: " if seeds else ""
        episodes = np.arange(1, len(scores) + 1)
        top.plot(episodes, scores, color=color, alpha=0.35 / max(1, len(seeds)) ** 0.5,
                 linewidth=0.8, label=None if seeds else "episode return")  # fmt: skip
        top.plot(episodes, moving_average(scores), color=color, linewidth=2,
                 label=f"{name}mean of last {WINDOW}")  # fmt: skip
        if losses is not None:
            learned = True
            finite = np.isfinite(losses) & (losses > 0)
            bottom.plot(episodes[finite], losses[finite], color=color if seeds else "tab:red",
                        linewidth=0.8)  # fmt: skip
            if finite.any():
                bottom.set_yscale("log")
    _solved_line(top, threshold)
    top.set_ylabel("return")
    top.set_title(title, fontsize=9)
    top.legend(loc="lower right", fontsize=8)
    if learned:
        bottom.set_ylabel("mean TD loss")
    else:
        bottom.text(0.5, 0.5, "no losses: this agent does not learn", ha="center",
                    va="center", transform=bottom.transAxes, color="gray")  # fmt: skip
        bottom.set_yticks([])
    bottom.set_xlabel("episode")
    fig.tight_layout()
    save_figure(fig, path)


def plot_trials(view: SweepView, plots: PlotSet) -> None:
    """One picture per finished trial of both phases, redrawn only when out of date."""
    threshold = view.space.solved_threshold
    for kind, trials in ((SEARCH, view.search), (RERUNS, view.reruns)):
        for trial in trials:
            source = layout.trial_dir(view.folder, kind, trial.number)
            result = source / trial_files.RESULT
            if not result.exists():
                continue  # not finished, or its files live on another machine
            path = picture_path(view, layout.TRIALS_DIR[kind], f"{trial.number}.png")
            if path.exists() and path.stat().st_mtime >= result.stat().st_mtime:
                plots.kept += 1
                continue
            label = trial.user_attrs.get("label", f"trial {trial.number}")
            value = f"pruned ({stopped(trial)})" if trial.value is None else f"{trial.value:.2f}"
            title = f"{view.space.name} {label} (#{trial.number}): {value}"
            if trial.user_attrs.get("seeds"):
                title += f", the {view.space.seed_score} of {len(trial.user_attrs['seeds'])} seeds"
            title += f"\n{params_text(trial.params)}"
            plot_trial(source, path, title, threshold)
            plots.written.append(path)


def plot_leaderboard(view: SweepView, path: Path) -> str | None:
    if not view.space.leaderboard_top:
        return "this space has no leaderboard phase"
    board = leaderboard(view.search, view.reruns, view.space)
    if board.empty:
        return "no leaderboard re-runs yet"
    runs = [c for c in board.columns if str(c).startswith("Run ")]
    fig, ax = pyplot().subplots(figsize=(max(6, 0.6 * len(board) + 2), 5))
    rng = np.random.default_rng(0)  # jitter only, fixed so pictures are reproducible
    for i, row in board.iterrows():
        values = row[runs].astype(float).dropna().to_numpy()
        ax.scatter(i + rng.uniform(-0.12, 0.12, len(values)), values, color="tab:blue",
                   alpha=0.6, s=18, label="run" if i == 0 else None)  # fmt: skip
        if len(values):
            low, high = row["CI low"], row["CI high"]
            span = [[row["Average"] - low], [high - row["Average"]]] if math.isfinite(low) else 0
            tied = row["vs 1st"] == "tied"
            label = f"mean, {intervals.CONFIDENCE:.0%} CI" if i == 0 else None
            ax.errorbar(i, row["Average"], yerr=span, fmt="D", capsize=4,
                        color="tab:orange" if tied else "black", label=label)  # fmt: skip
            ax.scatter(i + 0.22, row["IQM"], marker="_", s=120, color="tab:red",
                       label="IQM" if i == 0 else None)  # fmt: skip
    _solved_line(ax, view.space.solved_threshold)
    ax.set_xticks(range(len(board)), [f"conf {c}" for c in board["Conf."]], rotation=45,
                  ha="right")  # fmt: skip
    ax.set_ylabel(f"{view.space.objective} score")
    ax.set_title(f"{view.space.name}: top {len(board)} configurations, {len(runs)} seeds each"
                 "\norange: not separated from rank 1 (Welch's t, 95%)", fontsize=10)  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    return None


def plot_top_curves(view: SweepView, path: Path) -> str | None:
    top = view.space.leaderboard_top or 10
    best = sorted(completed(view.search), key=lambda t: (-t.value, t.number))[:top]
    curves = []
    for trial in best:
        found = trial_files.read_curves(layout.trial_dir(view.folder, SEARCH, trial.number),
                                        ("scores",))  # fmt: skip
        if "scores" in found:
            curves.append((trial, found["scores"]))
    if not curves:
        return "no finished trial has its scores here"
    fig, ax = pyplot().subplots(figsize=(9, 5.5))
    colors = pyplot().cm.viridis(np.linspace(0, 0.9, len(curves)))
    for color, (trial, scores) in zip(colors, curves, strict=True):
        label = trial.user_attrs.get("label", f"trial {trial.number}")
        ax.plot(np.arange(1, len(scores) + 1), moving_average(scores), color=color,
                linewidth=1.4, label=f"{label}: {trial.value:.1f}")  # fmt: skip
    _solved_line(ax, view.space.solved_threshold)
    ax.set_xlabel("episode")
    ax.set_ylabel(f"mean return of the last {WINDOW} episodes")
    ax.set_title(f"{view.space.name}: the {len(curves)} best trials", fontsize=10)
    ax.legend(fontsize=7, ncol=2 if len(curves) > 8 else 1)
    fig.tight_layout()
    save_figure(fig, path)
    return None


def plot_rerun_curves(view: SweepView, path: Path) -> str | None:
    """Each leaderboard configuration's learning curve over its seeds: the IQM of the
    runs' moving averages at each episode, with its 95% bootstrap band, up to the
    episode every run reached (runs of one step budget end at different episodes)."""
    if not view.space.leaderboard_top:
        return "this space has no leaderboard phase"
    by_rank: dict[int, list[np.ndarray]] = {}
    for run in sorted(completed(view.reruns), key=lambda t: t.number):
        found = trial_files.read_curves(layout.trial_dir(view.folder, RERUNS, run.number),
                                        ("scores",))  # fmt: skip
        rank = run.user_attrs.get("rank")
        ranking = rank is not None and not racing.is_confirmation(run)  # as the board's Runs
        if ranking and "scores" in found and len(found["scores"]):
            by_rank.setdefault(rank, []).append(found["scores"])
    if not by_rank:
        return "no leaderboard re-run has its scores here"
    board = leaderboard(view.search, view.reruns, view.space)
    fig, ax = pyplot().subplots(figsize=(9, 5.5))
    colors = pyplot().cm.viridis(np.linspace(0, 0.9, len(board)))
    for color, (_, row) in zip(colors, board.iterrows(), strict=True):
        runs = by_rank.get(row["Conf."], [])
        if not runs:
            continue
        length = min(len(r) for r in runs)
        curves = np.stack([moving_average(r)[:length] for r in runs])
        middle, low, high = intervals.curve_band(curves)
        episodes = np.arange(1, length + 1)
        ax.plot(episodes, middle, color=color, linewidth=1.4,
                label=f"rank {row['Rank']} (conf {row['Conf.']}), {len(runs)} seeds")  # fmt: skip
        if len(runs) > 1:
            ax.fill_between(episodes, low, high, color=color, alpha=0.2, linewidth=0)
    _solved_line(ax, view.space.solved_threshold)
    ax.set_xlabel("episode (up to the shortest run's last)")
    ax.set_ylabel(f"IQM over seeds of the last-{WINDOW} mean return")
    ax.set_title(f"{view.space.name}: the leaderboard's re-runs, IQM with its "
                 f"{intervals.CONFIDENCE:.0%} bootstrap band", fontsize=10)  # fmt: skip
    ax.legend(fontsize=7, ncol=2 if len(board) > 8 else 1)
    fig.tight_layout()
    save_figure(fig, path)
    return None


def plot_param_effects(view: SweepView, path: Path) -> str | None:
    """The objective against each parameter: one panel per parameter.

    Few distinct values (categorical, grids): a box per value with every
    trial as a dot; continuous: a scatter, on a log axis for log-scale ranges.
    """
    trials = completed(view.search)
    names = sorted({name for t in trials for name in t.params})
    if not trials or not names:
        return "no finished trials with searched parameters"
    log_scale = {p.name for p in view.space.hyperparameters if p.log}
    columns = min(3, len(names))
    rows = math.ceil(len(names) / columns)
    fig, axes = pyplot().subplots(rows, columns, figsize=(4.2 * columns, 3.4 * rows), squeeze=False)
    rng = np.random.default_rng(0)
    for ax, name in zip(axes.flat, names, strict=False):
        pairs = [(t.params[name], t.value) for t in trials if name in t.params]
        distinct = sorted({v for v, _ in pairs}, key=lambda v: (isinstance(v, str), v))
        numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in distinct)
        if numeric and len(distinct) > 8:
            ax.scatter([v for v, _ in pairs], [s for _, s in pairs], s=14, alpha=0.6)
            if name in log_scale:
                ax.set_xscale("log")
        else:
            groups = [[s for v, s in pairs if v == value] for value in distinct]
            ax.boxplot(groups, showfliers=False)
            for i, group in enumerate(groups, start=1):
                ax.scatter(i + rng.uniform(-0.15, 0.15, len(group)), group, s=10, alpha=0.5,
                           color="tab:blue")  # fmt: skip
            ticks = [f"{v:g}" if isinstance(v, float) else str(v) for v in distinct]
            ax.set_xticks(range(1, len(distinct) + 1), ticks)
        _solved_line(ax, view.space.solved_threshold)
        ax.set_title(name, fontsize=10)
        ax.set_ylabel("objective", fontsize=8)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    fig.suptitle(f"{view.space.name}: objective by hyperparameter ({len(trials)} trials)",
                 fontsize=11)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, path)
    return None


def _optuna_study(view: SweepView) -> optuna.Study:
    """An in-memory copy of the finished search trials, for Optuna's own plots."""
    study = optuna.create_study(direction="maximize")
    study.add_trials([t for t in view.search if t.state == TrialState.COMPLETE])
    return study


def _optuna_plot(draw: Callable[[optuna.Study], plt.Axes], view: SweepView,
                 path: Path) -> str | None:  # fmt: skip
    if len(completed(view.search)) < 2:
        return "fewer than 2 finished trials"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Optuna marks its matplotlib plots experimental
        try:
            ax = draw(_optuna_study(view))
        except (ValueError, RuntimeError) as error:  # e.g. no parameter varies
            pyplot().close("all")
            return f"Optuna could not draw it ({error})"
    fig = ax.figure
    fig.set_size_inches(8, 5)
    fig.tight_layout()
    save_figure(fig, path)
    return None


def plot_history(view: SweepView, path: Path) -> str | None:
    pyplot()  # its backend first
    from optuna.visualization.matplotlib import plot_optimization_history

    return _optuna_plot(plot_optimization_history, view, path)


def plot_importances(view: SweepView, path: Path) -> str | None:
    pyplot()  # its backend first
    from optuna.visualization.matplotlib import plot_param_importances

    finished = completed(view.search)
    names = sorted({n for t in finished for n in t.params})
    if not any(len({t.params.get(n) for t in finished}) > 1 for n in names):
        return "no searched parameter takes more than one value"
    # named in a fixed order: Optuna otherwise takes them in a set's order, which
    # changes from process to process, and ties in importance then swap their bars
    return _optuna_plot(functools.partial(plot_param_importances, params=names), view, path)


def plot_checkpoints(view: SweepView, path: Path) -> str | None:
    """Each search trial's greedy evaluations at its pruner's checkpoints (the
    intermediate values of the study), one line per trial, against env steps; a
    cross where the pruner stopped a trial, a dot where a trial ran to the end."""
    if not view.space.pruner.active:
        return "this space has no pruner"
    trials = [t for t in view.search if t.state.is_finished() and t.intermediate_values]
    if not trials:
        return "no trial has reached a checkpoint yet"
    fig, ax = pyplot().subplots(figsize=(9, 5.5))
    for trial in trials:
        steps = sorted(trial.intermediate_values)
        values = [trial.intermediate_values[s] for s in steps]
        pruned = trial.state == TrialState.PRUNED
        color = "tab:red" if pruned else "tab:blue"
        ax.plot(steps, values, color=color, alpha=0.25 if pruned else 0.6, linewidth=0.8)
        ax.scatter(steps[-1:], values[-1:], marker="x" if pruned else "o", s=14, color=color,
                   alpha=0.6)  # fmt: skip
    counts = [sum(t.state == TrialState.PRUNED for t in trials), 0]
    counts[1] = len(trials) - counts[0]
    ax.plot([], [], color="tab:red", marker="x", label=f"pruned there ({counts[0]})")
    ax.plot([], [], color="tab:blue", marker="o", label=f"went on to the end ({counts[1]})")
    _solved_line(ax, view.space.solved_threshold)
    ax.set_xscale("log")
    ax.set_xlabel("env steps (log scale)")
    ax.set_ylabel(f"mean greedy return ({view.space.pruner.eval_episodes} episodes)")
    ax.set_title(f"{view.space.name}: the {view.space.pruner.name} pruner's evaluations",
                 fontsize=10)  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    return None


def plot_pareto(view: SweepView, path: Path) -> str | None:
    """A multi-objective search: every finished trial by its first two objectives, the
    Pareto front (``pareto.front``, over all the objectives) in red, joined up when
    there are only these two."""
    space = view.space
    if not space.objectives:
        return "this space has one objective"
    done = [t for t in completed(view.search) if pareto.vector(t) is not None]
    if not done:
        return "no trial has finished yet"
    (x_name, x_way), (y_name, y_way) = space.objectives[:2]
    front = {t.number for t in pareto.front(done, space.objectives)}

    def point(trial: optuna.trial.FrozenTrial) -> tuple[float, float] | None:
        x, y = pareto.vector(trial)[:2]
        return None if x is None or y is None else (x, y)

    drawn = [(t, xy) for t in done if (xy := point(t)) is not None]
    fig, ax = pyplot().subplots(figsize=(7.5, 5.5))
    others = [xy for t, xy in drawn if t.number not in front]
    ours = sorted(xy for t, xy in drawn if t.number in front)
    if others:
        ax.scatter(*zip(*others, strict=True), s=16, color="tab:blue", alpha=0.6,
                   label=f"other trials ({len(others)})")  # fmt: skip
    if ours:
        # joined up where it is a front of these two alone (a staircase), else points
        ax.plot(*zip(*ours, strict=True), color="tab:red", marker="o", markersize=5,
                linestyle="-" if len(space.objectives) == 2 else "",
                label=f"Pareto front ({len(ours)})")  # fmt: skip
    missing = len(done) - len(drawn)
    if missing:
        ax.plot([], [], linestyle="", label=f"{missing} never reached the threshold: not drawn")
    ax.set_xlabel(f"{x_name} ({x_way})")
    ax.set_ylabel(f"{y_name} ({y_way})")
    more = len(space.objectives) - 2
    ax.set_title(f"{space.name}: {len(done)} finished search trials"
                 + (f" (the front counts {more} more objective(s))" if more else ""),
                 fontsize=10)  # fmt: skip
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path)
    return None


MAX_LINEAGE_COLUMNS = 4  # populations drawn side by side (the best ones)


def plot_lineage(view: SweepView, path: Path) -> str | None:
    """A PBT sweep's lineages: one column per population (the best first), a row
    for the round scores and one per recorded hyperparameter (mutated, then
    carried: a copy takes its source's), one line per
    member (its best member in colour), a cross where a member copied another
    and took its explored hyperparameters."""
    pbt = view.space.pbt
    if pbt is None:
        return "this space does not use population-based training"
    best = itertools.islice(finished_populations(view), MAX_LINEAGE_COLUMNS)
    # drawn from those of the best populations whose files are here
    found = [(trial, files[1], files[0]["best_member"])
             for trial, files, _ in best if files is not None]  # fmt: skip
    if not found:
        return "no finished population has its lineage here"
    rows = ["score", *pbt.plan.recorded]
    fig, axes = pyplot().subplots(len(rows), len(found), sharex=True, squeeze=False,
                                  figsize=(5.5 * len(found), 2.4 * len(rows)))  # fmt: skip
    for column, (trial, lineage, best) in enumerate(found):
        members = sorted({e["member"] for e in lineage})
        levels = {name: _levels([e["params"][name] for e in lineage], pbt.plan, name)
                  for name in pbt.plan.recorded}  # fmt: skip
        for member in members:
            entries = [e for e in lineage if e["member"] == member]
            steps = [e["steps"] for e in entries] + [view.space.budget.max_steps]
            style = dict(color="tab:blue", linewidth=1.6, zorder=3) if member == best else dict(
                color="0.6", linewidth=0.7, alpha=0.7)  # fmt: skip
            scored = [(e["steps"], e["score"]) for e in entries if e["score"] is not None]
            if scored:
                axes[0][column].plot(*zip(*scored, strict=True), **style)
            copies = [e for e in entries if e["copied"] is not None]
            for row, name in enumerate(pbt.plan.recorded, start=1):
                values = [_plottable(e["params"][name], levels[name]) for e in entries]
                values.append(values[-1])  # held to the end of the budget
                axes[row][column].step(steps, values, where="post", **style)
                axes[row][column].scatter([e["steps"] for e in copies],
                                          [_plottable(e["params"][name], levels[name])
                                           for e in copies],
                                          marker="x", s=14, color="tab:red", zorder=4)  # fmt: skip
            axes[0][column].scatter([e["steps"] for e in copies], [e["score"] for e in copies],
                                    marker="x", s=14, color="tab:red", zorder=4)  # fmt: skip
        axes[0][column].set_title(
            f"{trial.user_attrs.get('label')} (#{trial.number}): "
            f"best member {best}, {trial.value:.1f}",
            fontsize=9,
        )
        for row, name in enumerate(rows):
            axes[row][0].set_ylabel(name if row else
                                    f"round score ({pbt.plan.eval_episodes} ep.)")  # fmt: skip
            choices = levels[name] if row else None
            if choices is not None:  # a category's place, named by its value
                axes[row][column].set_yticks(range(len(choices)), [str(c) for c in choices])
                axes[row][column].set_ylim(-0.5, len(choices) - 0.5)
                continue
            values = [v for line in axes[row][column].get_lines() for v in line.get_ydata()]
            if row and values and min(values) > 0 and max(values) / min(values) > 20:
                axes[row][column].set_yscale("log")
        axes[-1][column].set_xlabel("env steps of each member")
    _solved_line(axes[0][0], view.space.solved_threshold)
    axes[0][0].plot([], [], color="tab:red", marker="x", linestyle="", label="copied a member")
    axes[0][0].plot([], [], color="tab:blue", label="best member")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(f"{view.space.name}: population-based training, a round every "
                 f"{pbt.plan.interval:,} env steps", fontsize=10)  # fmt: skip
    fig.tight_layout()
    save_figure(fig, path)
    return None


def _levels(values: list, plan, name: str) -> list | None:
    """The categories of a hyperparameter's axis, or None where every value is a
    number (an axis of numbers): its choices in the space's order when it is
    mutated from a list, then any other value as first met (text, booleans)."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return None
    levels: list = []
    choices = [c for m in plan.mutables if m.name == name for c in m.choices]
    for value in [*choices, *values]:
        if _place(levels, value) is None:
            levels.append(value)
    return levels


def _place(levels: list, value) -> int | None:
    """Where ``value`` is among ``levels`` (``True`` is not 1), or None."""
    return next((i for i, level in enumerate(levels)
                 if level == value and type(level) is type(value)), None)  # fmt: skip


def _plottable(value, levels: list | None):
    """A hyperparameter on its axis: a number as it is, else its category's place."""
    return value if levels is None else _place(levels, value)


SUMMARY_PLOTS: dict[str, Callable[[SweepView, Path], str | None]] = {
    "leaderboard.png": plot_leaderboard,
    "top_curves.png": plot_top_curves,
    "rerun_curves.png": plot_rerun_curves,
    "param_effects.png": plot_param_effects,
    "history.png": plot_history,
    "importances.png": plot_importances,
    "checkpoints.png": plot_checkpoints,
    "lineage.png": plot_lineage,
    "pareto.png": plot_pareto,
}


def plot_sweep(view: SweepView) -> PlotSet:
    """Draw every picture of a sweep into ``<sweep>/plots/``."""
    plots = PlotSet(picture_path(view))
    with artifacts.writing(plots.folder, "plots"):
        plot_trials(view, plots)
        for name, draw in SUMMARY_PLOTS.items():
            path = picture_path(view, name)
            why = draw(view, path)
            if why is None:
                plots.written.append(path)
            else:
                plots.skipped[name] = why
                path.unlink(missing_ok=True)  # an old picture would no longer be true
    return plots


def summary(plots: PlotSet) -> str:
    """What was drawn, in a line or two for the terminal."""
    per_trial = sum(1 for p in plots.written if p.parent != plots.folder)
    overview = [p.name for p in plots.written if p.parent == plots.folder]
    text = f"plots in {plots.folder}/: {', '.join(overview) or 'no summary plots'}"
    text += f"; {per_trial + plots.kept} per-trial pictures ({per_trial} new)"
    if plots.skipped:
        text += "\n  not drawn: " + "; ".join(f"{k} ({v})" for k, v in plots.skipped.items())
    return text
