"""Reading a sweep back: find it, load its trials, print its leaderboard."""

from __future__ import annotations

import textwrap
from dataclasses import dataclass
from pathlib import Path

import optuna
import pandas as pd
from optuna.trial import FrozenTrial

from agents.pbt import PBTPlan, finite_number, lineage_problem
from agents.validation import show
from sweeper.results import artifacts, intervals, layout, racing, trial_files
from sweeper.results.history import read_runs, runs_summary
from sweeper.results.leaderboard import completed, leaderboard, pareto_table, search_table
from sweeper.results.standing import Standing, standing
from sweeper.results.study import (
    RERUNS,
    SEARCH,
    open_storage,
    read_storage,
    redact,
    resolve_storage,
    study_name,
)
from sweeper.space import Space, load_space, parse_space
from sweeper.space.schema import is_sweep_name


@dataclass
class SweepView:
    folder: Path
    space: Space
    search: list[FrozenTrial]
    reruns: list[FrozenTrial]


def find_sweeps(results_root: Path) -> list[Path]:
    """Sweep folders under ``results_root``, most recently changed first."""
    if not results_root.is_dir():
        return []
    found = [p.parent for p in results_root.glob(f"*/{layout.SWEEP_RECORD}")]
    return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)


def resolve_sweep(results_root: Path, name: str | None) -> Path:
    """The folder of sweep ``name`` in ``results_root`` (None: the most recent one).

    ``name`` is a sweep's name, never a path: ``../elsewhere`` or ``/tmp/x``
    would have ``report --html``, ``plot`` and ``replay --video`` write outside
    the results folder (``--results`` reads another one). So the folder is
    always a direct child of ``results_root``, which ``artifacts.sweep_path``
    relies on. A space file's name (``my_space.yaml``, as given to ``sweeper run``)
    stands for the sweep it makes (:func:`sweep_named_by`)."""
    sweeps = find_sweeps(results_root)
    space_file = name is not None and name.endswith((".yaml", ".yml"))
    if space_file and not (results_root / name / layout.SWEEP_RECORD).is_file():
        name = sweep_named_by(name)
    if name is None:
        if not sweeps:
            raise ValueError(f"no sweeps in {results_root}; run one with `sweeper run SPACE`")
        return sweeps[0]
    if not is_sweep_name(name):
        raise ValueError(f"sweep: expected the name of a sweep in {results_root}, got {name!r} "
                         "(--results reads sweeps in another folder)")  # fmt: skip
    folder = results_root / name
    if not (folder / layout.SWEEP_RECORD).is_file():
        known = ", ".join(p.name for p in sweeps) or "none"
        raise ValueError(f"unknown sweep {name!r} in {results_root}; existing sweeps: {known}")
    return folder


def sweep_named_by(space_file: str) -> str:
    """The sweep ``sweeper run SPACE_FILE`` makes (without ``--seed`` or ``--name``): the
    file's ``name:``, else its stem. SpaceError if it is not a readable space file."""
    return load_space(space_file, check_memory=False).name


def load_sweep(folder: Path, storage_url: str | None = None) -> SweepView:
    """A sweep from its folder's record, or, for a folder this machine does not
    have, from the storage alone (the search study records the space)."""
    record_path = folder / layout.SWEEP_RECORD
    if record_path.is_file():
        record = artifacts.read_json(record_path)
        space = parse_space(record["space"], source=str(record_path), default_name=folder.name)
        storage = read_storage(resolve_storage(record["storage"], storage_url, folder), folder)
    else:
        if storage_url is None:
            raise ValueError(f"no sweep at {folder}; pass --storage to read one from its storage")
        space = space_from_storage(folder.name, storage_url)
        storage = open_storage(storage_url, folder)

    def trials(phase: str) -> list[FrozenTrial]:
        try:
            study = optuna.load_study(study_name=study_name(space.name, phase), storage=storage)
        except KeyError:
            return []
        return study.get_trials(deepcopy=False)

    return SweepView(folder, space, trials(SEARCH), trials(RERUNS))


def space_from_storage(name: str, storage_url: str) -> Space:
    """The resolved space a sweep recorded in its search study."""
    source = f"{redact(storage_url)} (study {name})"
    try:
        study = optuna.load_study(study_name=name, storage=open_storage(storage_url, Path(".")))
    except KeyError:
        raise ValueError(f"{source}: no such sweep in the storage") from None
    if "space" not in study.user_attrs:
        raise ValueError(f"{source}: the study records no search space")
    return parse_space(study.user_attrs["space"], source=source, default_name=name)


SCORE_PREFIXES = (
    "Search",
    "Average",
    "Std",
    "Score",
    "Seconds",
    "Run ",
    "IQM",
    "CI ",
    "P(",
    "Confirm",
)


def is_score_column(name: object) -> bool:
    """Scores print with two decimals; hyperparameters as written (5e-04)."""
    return str(name).startswith(SCORE_PREFIXES)


def format_table(frame: pd.DataFrame) -> str:
    """A plain-text table: scores with two decimals, hyperparameters as written (5e-04)."""
    if frame.empty:
        return "(no rows)"
    formatters = {}
    for column in frame.columns:
        if frame[column].dtype.kind != "f":
            continue
        if is_score_column(column):
            formatters[column] = lambda v: "-" if pd.isna(v) else f"{v:.2f}"
        else:
            formatters[column] = lambda v: "-" if pd.isna(v) else f"{v:g}"
    return frame.to_string(index=False, formatters=formatters, na_rep="-")


def readable(frame: pd.DataFrame) -> pd.DataFrame:
    """A leaderboard as a person reads it (the terminal table, Markdown, the page):
    the mean's interval in one cell, ``[low, high]``, and the solved runs with
    their rate's interval, ``4/5 [0.38, 0.96]``. Other frames are left as they are."""
    if "CI low" not in frame.columns:
        return frame
    out = frame.copy()
    out.insert(
        out.columns.get_loc("CI low"),
        f"{intervals.CONFIDENCE:.0%} CI",
        [_pair(lo, hi) for lo, hi in zip(out["CI low"], out["CI high"], strict=True)],
    )
    if "Solved rate" in out.columns and out["Solved rate"].notna().any():
        out.insert(out.columns.get_loc("Solved") + 1, "Solved runs", [
            "-" if pd.isna(rate) else f"{round(rate * n)}/{n} {_pair(lo, hi)}"
            for rate, n, lo, hi in zip(out["Solved rate"], out["Runs"], out["Solved low"],
                                       out["Solved high"], strict=True)
        ])  # fmt: skip
    if "Confirm CI low" in out.columns:
        spans = zip(out["Confirm CI low"], out["Confirm CI high"], strict=True)
        out.insert(out.columns.get_loc("Confirm runs") + 1,
                   f"Confirm {intervals.CONFIDENCE:.0%} CI",
                   [_pair(lo, hi) for lo, hi in spans])  # fmt: skip
    joined = ["CI low", "CI high", "Solved rate", "Solved low", "Solved high", "Confirm CI low",
              "Confirm CI high"]  # fmt: skip
    runs = [c for c in out.columns if str(c).startswith("Run ")]
    if len(runs) > MAX_RUN_COLUMNS:  # a race's: the csv and json keep every run
        joined += runs
    return out.drop(columns=[c for c in joined if c in out.columns])


# Beyond this many seeds (a race's max_seeds), a person's table leaves out the runs.
MAX_RUN_COLUMNS = 6


def _pair(low: float, high: float) -> str:
    return "-" if pd.isna(low) else f"[{low:.2f}, {high:.2f}]"


def raced(space: Space) -> str:
    race = space.leaderboard_race
    return "" if race is None else (f", then raced in rounds of {race.round} up to "
                                    f"{race.max_seeds}")  # fmt: skip


def verdict(board: pd.DataFrame, view: SweepView) -> list[str]:
    """In words: what the intervals are, whether rank 1 is separated, how a race
    ended and what the confirmation runs say."""
    space = view.space
    race = space.leaderboard_race
    level = f"{race.confidence if race else intervals.CONFIDENCE:.0%}"
    lines = [
        f"CI: {intervals.DESCRIPTION} (measured: {intervals.COVERAGE}); "
        "IQM: the mean of the middle half; "
        "P(1st better): the chance a run of rank 1 beats a run of the row; "
        f"tied: rank 1's lead is inside the {level} interval of the difference (Welch's t)."
    ]
    others = board.iloc[1:]
    tied = others.loc[others["vs 1st"] == "tied", "Rank"].tolist()
    unknown = others.loc[others["vs 1st"] == "-", "Rank"].tolist()
    if len(board) < 2:
        lines.append("One configuration: nothing to separate it from.")
    elif tied:
        ranks = ", ".join(str(r) for r in tied)
        plural = "s" * (len(tied) > 1)
        lines.append(f"Rank 1 is not separated at {level} from rank{plural} {ranks}: with "
                     "these seeds, which of them is best cannot be told.")  # fmt: skip
    elif unknown:
        lines.append(f"Rank 1 is separated from every row with two runs or more at {level}; "
                     "rows with fewer cannot be told.")  # fmt: skip
    else:
        lines.append(f"Rank 1 is separated from every other row at {level}.")
    if race is not None:
        now = racing.standing(view.reruns, space)
        lines.append(f"Race: {racing.stop_reason(now, space)}. Runs: the seeds each "
                     "configuration got; Race: where it ended.")  # fmt: skip
    if space.leaderboard_confirm:
        lines.append(_confirmation(board, space.leaderboard_confirm))
    return lines


def _confirmation(board: pd.DataFrame, seeds: int) -> str:
    """The winner's unbiased score beside the one that chose it."""
    first = board.iloc[0]
    said = (f"Average is the ranking's mean, selected as the best of {len(board)}, so "
            f"biased upward; Confirm is the mean of {seeds} further fresh seeds for rank 1 "
            "and whatever was tied with it, seeds that chose nothing.")  # fmt: skip
    if first["Confirm runs"] == 0:
        return said
    low, high = first["Confirm CI low"], first["Confirm CI high"]
    span = "" if pd.isna(low) else f" [{low:.2f}, {high:.2f}]"
    gap = first["Confirm"] - first["Average"]
    return (f"{said} Rank 1: selected {first['Average']:.2f}, confirmed "
            f"{first['Confirm']:.2f}{span} ({gap:+.2f}).")  # fmt: skip


def status_line(view: SweepView) -> str:
    space = view.space
    s = standing(SEARCH, space.trials, view.search, live=[])
    parts = [
        f"sweep {space.name} ({', '.join(space.agents)}, {space.sampler} sampler, {space.env.id})",
        f"{s.finished}/{space.trials} trials finished",
    ]
    extras = [
        f"{n} {what}"
        for n, what in ((s.pruned, "pruned"), (s.failed, "failed"), (s.running, "running"))
        if n
    ]
    if s.pruned:
        extras[0] += ": " + ", ".join(f"{n} {why}" for why, n in s.pruned_reasons.most_common())
    if extras:
        parts[-1] += f" ({', '.join(extras)})"
    return ": ".join(parts[:1]) + ": " + "; ".join(parts[1:])


def reruns_done(view: SweepView) -> bool:
    """Whether the leaderboard re-runs were queued and have all finished, and no
    round of a race or of its confirmation is still to come."""
    return rerun_standing(view).complete and not racing.standing(view.reruns, view.space).due


def rerun_standing(view: SweepView) -> Standing:
    """The re-runs' counts: all are queued at once, so every one that counts is planned."""
    return standing(RERUNS, 0, view.reruns, [])


def result_table(view: SweepView, top: int | None = None) -> tuple[str, pd.DataFrame]:
    """The table a report shows: ("leaderboard", rows) once the re-runs are done,
    ("search", the best single-seed trials) before."""
    top = top or view.space.leaderboard_top or 10
    if reruns_done(view):
        return "leaderboard", leaderboard(view.search, view.reruns, view.space).head(top)
    return "search", search_table(view.search, view.space, top)


def render_report(view: SweepView, top: int | None = None) -> str:
    """The leaderboard in the shape of Gülsøy's Table I, or the search scores before it."""
    space = view.space
    top = top or space.leaderboard_top or 10
    lines = [status_line(view)]
    clock = runs_summary(read_runs(view.folder))
    if clock:
        lines.append(clock)
    reruns = rerun_standing(view)
    if space.pbt is not None:
        lines.extend(population_report(view, top))
    if space.objectives:
        lines.extend(pareto_report(view))
    if reruns_done(view):
        board = result_table(view, top)[1]
        threshold = space.solved_threshold
        solved = "no solved return" if threshold is None else f"Solved = Average >= {threshold:g}"
        what = ("PBT members' schedules, each replayed from scratch" if space.pbt
                else "configurations, each re-trained")  # fmt: skip
        lines.append(
            f"\nLeaderboard: top {len(board)} {what} with "
            f"{space.leaderboard_seeds} fresh seeds{raced(space)} (objective: {space.objective}; "
            f"{solved})"
        )
        lines.append(format_table(readable(board)))
        lines.extend(textwrap.fill(line, 100) for line in verdict(board, view))
        csv = view.folder / layout.LEADERBOARD_CSV
        if csv.exists():
            lines.append(f"\nsaved as {csv}")
    elif space.pbt is not None:
        if reruns.planned:
            lines.append(f"\nLeaderboard replays in progress: {reruns.finished}/"
                         f"{reruns.planned} done.")  # fmt: skip
    else:
        if space.leaderboard_top == 0:
            lines.append("\nThis space has no leaderboard phase (leaderboard.top: 0). "
                         f"{search_scores(space).capitalize()}:")  # fmt: skip
        elif reruns.planned:
            lines.append(
                f"\nLeaderboard re-runs in progress: {reruns.finished}/"
                f"{reruns.planned} done. Until they finish, the scores below "
                f"are {search_scores(space)}."
            )
        else:
            lines.append(
                "\nNo leaderboard yet: the re-runs over several seeds start when the "
                f"search finishes. {search_scores(space).capitalize()} so far:"
            )
        lines.append(format_table(search_table(view.search, space, top)))
    plots = view.folder / layout.PLOTS_DIR
    if plots.is_dir():
        lines.append(f"plots: {plots}/ (redraw with `sweeper plot {space.name}`)")
    else:
        lines.append(f"no plots yet: `sweeper plot {space.name}` draws them")
    return "\n".join(lines)


def pareto_report(view: SweepView) -> list[str]:
    """A multi-objective search: its Pareto front, as a table."""
    space = view.space
    table = pareto_table(view.search, space)
    wanted = ", ".join(f"{name} ({direction})" for name, direction in space.objectives)
    done = len(completed(view.search))
    if table.empty:
        return [f"\nPareto front of {wanted}: none yet (no trial has finished)"]
    return [f"\nPareto front of {wanted}: {len(table)} of the {done} finished search trials "
            "(no other finished trial is at least as good on every objective and better on "
            "one; its configurations are the leaderboard's):",
            format_table(table)]  # fmt: skip


def search_scores(space: Space) -> str:
    """What a search trial's score is, in words."""
    if space.seeds_per_trial == 1:
        return "single-seed search scores"
    return f"search scores, each the {space.seed_score} of {space.seeds_per_trial} seeds"


def population_report(view: SweepView, top: int) -> list[str]:
    """A PBT sweep (``sampler: pbt``): for each finished population, its best
    members and the schedule its best member trained with (its lineage)."""
    space = view.space
    pbt = space.pbt
    lines = [f"\nPopulation-based training: {space.trials} population(s) of {pbt.population} "
             f"members, a round every {pbt.plan.interval:,} env steps (the bottom "
             f"{pbt.plan.quantile:.0%} copy the top {pbt.plan.quantile:.0%}, then explore "
             f"{', '.join(pbt.mutate)}); {replays(space)}."]  # fmt: skip
    for trial, files, error in finished_populations(view):
        if files is None:
            lines.append(f"\n{trial.user_attrs.get('label')} (#{trial.number}): its files "
                         f"cannot be read here ({error})")  # fmt: skip
            continue
        result, lineage = files
        members = pd.DataFrame(result["members"])
        best = result["best_member"]
        lines.append(
            f"\n{trial.user_attrs.get('label')} (#{trial.number}): best member {best}, "
            f"greedy mean {trial.value:.2f} over {space.eval_episodes} episodes; median member "
            f"{members['eval_mean'].median():.2f}; {int(members['copies'].sum())} copies"
        )
        table = pd.DataFrame([{"Member": m["member"], **m["end"], "Score": m["eval_mean"],
                               "Copies": m["copies"]} for m in result["members"]])  # fmt: skip
        table = table.sort_values("Score", ascending=False, kind="stable").head(top)
        lines.append(format_table(table))
        lines.append(f"best member {best}'s schedule (hyperparameters from each round on):")
        lines.append(format_table(schedule(lineage, best)))
    return lines


def replays(space: Space) -> str:
    """What a PBT sweep's leaderboard does, in words."""
    if not space.leaderboard_top:
        return "no leaderboard (leaderboard.top: 0)"
    return (
        f"its leaderboard replays the schedules of the best {space.leaderboard_top} "
        f"members from scratch, on {space.leaderboard_seeds} fresh seeds each"
    )


def finished_populations(view: SweepView):
    """Each finished PBT population, best first: (trial, (result, lineage), None),
    or (trial, None, why) where its folder is not here (a sweep read from its
    storage on another machine). A damaged file is a ``DamagedFile``."""
    for trial in sorted(completed(view.search), key=lambda t: -t.value):
        folder = layout.trial_dir(view.folder, SEARCH, trial.number)
        if not folder.is_dir():
            yield trial, None, f"no folder {folder}"
            continue
        assert view.space.pbt is not None
        yield trial, population_files(view.folder, trial.number, view.space.pbt.plan), None


def population_files(folder: Path, number: int,
                     plan: PBTPlan | None = None) -> tuple[dict, list[dict]]:  # fmt: skip
    """A finished PBT population's ``result.json`` (with ``best_member`` and each
    member's summary: ``summary_problem``) and its lineage: one dict per member
    and round, as ``agents.pbt.lineage_problem`` says for ``plan`` (the same
    hyperparameters in every entry when None), each member's ``end`` its last
    round's params. DamagedFile naming the file otherwise."""
    trial = layout.trial_dir(folder, SEARCH, number)
    result_path, lineage_path = trial / trial_files.RESULT, trial / trial_files.LINEAGE
    result = trial_files.read_result(trial)
    members, best = result.get("members"), result.get("best_member")
    if not isinstance(members, list) or not members or not all(
            isinstance(m, dict) for m in members):  # fmt: skip
        raise artifacts.DamagedFile(result_path, "members: expected a list of each member's "
                                    "summary (not a PBT population's result)")  # fmt: skip
    for k, member in enumerate(members):
        problem = summary_problem(member, k)
        if problem:
            raise artifacts.DamagedFile(result_path, f"members[{k}]: {problem}")
    if type(best) is not int or not 0 <= best < len(members):
        raise artifacts.DamagedFile(result_path, f"best_member: expected a member below "
                                    f"{len(members)}, got {best!r}")  # fmt: skip
    lineage = trial_files.read_lineage(trial)
    problem = lineage_problem(lineage, len(members), plan)
    if problem:
        raise artifacts.DamagedFile(lineage_path, problem)
    last = lineage[-len(members) :]  # the last round, every member in order
    for k, member in enumerate(members):
        if member["end"] != last[k]["params"]:
            raise artifacts.DamagedFile(result_path, f"members[{k}]: end: not member {k}'s "
                                        f"hyperparameters of its last round in "
                                        f"{trial_files.LINEAGE}")  # fmt: skip
    return result, lineage


def summary_problem(member: dict, k: int) -> str | None:
    """Why ``member`` is not member ``k``'s summary as a population's ``result.json``
    holds it (what the report reads of it), or None: its number, its greedy
    ``eval_mean`` (a finite number, or none), how many ``copies`` it made, its
    ``end`` hyperparameters (a dict, checked against the lineage)."""
    for key in ("member", "eval_mean", "copies", "end"):
        if key not in member:
            return f"no {key!r} in it"
    if type(member["member"]) is not int or member["member"] != k:
        return f"member: expected {k}, got {show(member['member'])}"
    mean = member["eval_mean"]
    if mean is not None and not finite_number(mean):
        return f"eval_mean: expected a finite number or none, got {show(mean)}"
    if type(member["copies"]) is not int or member["copies"] < 0:
        return f"copies: expected a non-negative integer, got {show(member['copies'])}"
    if not isinstance(member["end"], dict):
        return f"end: expected a dict of hyperparameters, got {show(member['end'])}"
    return None


def schedule(lineage: list[dict], member: int) -> pd.DataFrame:
    """One member's rounds: the env step, its score there, whom it copied, and the
    hyperparameters it trained with from there on."""
    rows = [{"Steps": e["steps"], **e["params"], "Score": e["score"],
             "Copied": "-" if e["copied"] is None else str(e["copied"])}
            for e in lineage if e["member"] == member]  # fmt: skip
    return pd.DataFrame(rows)
