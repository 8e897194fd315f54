"""The ``sweeper`` command line: run, create, plan, report, plot, replay, train, worker, list.

Bad input (a malformed space, a bad flag) is one line on stderr naming the
file or flag, the key and what was expected, with exit code 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import re
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal, NoReturn

import yaml
from sqlalchemy.exc import SAWarning

from agents import AGENTS, Budget, ConfigError, EnvSpec, get_agent, make_config, plugins
from agents.base import EpisodeCapWarning, use_one_core
from agents.config import config_to_dict
from agents.validation import Positive, bounded, clip, show, validate
from sweeper import api
from sweeper.reports.export import FORMATS, compare, compare_title, render
from sweeper.reports.page import PAGE, write_page
from sweeper.reports.plots import plot_sweep, plot_trial
from sweeper.reports.plots import summary as plot_summary
from sweeper.reports.replay import ReplayError, replay
from sweeper.reports.report import (
    SweepView,
    find_sweeps,
    format_table,
    load_sweep,
    render_report,
    resolve_sweep,
    result_table,
    space_from_storage,
    status_line,
)
from sweeper.results import artifacts, intervals, trial_files
from sweeper.results.artifacts import ResultsError
from sweeper.results.folder import ResultsUnwritable, SweepMismatch, check_writable
from sweeper.results.history import format_duration
from sweeper.results.layout import VIDEOS_DIR, sweep_dir, trial_dir
from sweeper.results.leaderboard import params_text
from sweeper.results.locks import DriverBusy
from sweeper.results.standing import finished_in_plan
from sweeper.results.study import (
    RERUNS,
    SEARCH,
    StorageMismatch,
    StorageUrlError,
    parse_storage_url,
    redact,
    secrets_of,
)
from sweeper.run.trial import TrialFailed, TrialSpec, run_trial
from sweeper.run.worker import (
    DEFAULT_SIDE_BY_SIDE,
    EXIT_DISK,
    EXIT_INTERRUPTED,
    EXIT_TIME_LIMIT,
    STOPPED_AT_TIME_LIMIT,
    work_sweep,
    worker_job,
)
from sweeper.space import (
    Space,
    SpaceError,
    available_spaces,
    build_env,
    load_space,
)
from sweeper.space.schema import (
    DEFAULT_WORKERS,
    MAX_TRIALS,
    EnvDocument,
    EvalEpisodes,
    Seed,
    SideBySide,
    SweepName,
    TimeLimit,
    Workers,
)
from sweeper.space.seeding import MAX_SEED, derive_seed

EXIT_BAD_INPUT = 2
# An error is one line: control characters escaped, and never longer than this
# (the longest real ones list an agent's hyperparameters, about 300 characters).
MAX_ERROR_CHARS = 600


class UsageError(ValueError):
    """Bad command-line input; the message names the flag."""


def one_line_warnings(show: Any) -> Any:
    """``show`` (``warnings.showwarning``), except that the sweeper's own notices
    (``EpisodeCapWarning``) print as one ``sweeper: warning:`` line, once a command."""
    if getattr(show, "one_line", False):
        return show
    shown: set[str] = set()

    def one_line(message, category, *rest, **named) -> None:  # type: ignore[no-untyped-def]
        if issubclass(category, EpisodeCapWarning):
            if str(message) not in shown:
                shown.add(str(message))
                print(f"sweeper: warning: {message}", file=sys.stderr)
        else:
            show(message, category, *rest, **named)

    one_line.one_line = True  # type: ignore[attr-defined]
    return one_line


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # SQLAlchemy warns, over two lines each time a storage opens, about URL query
    # arguments its dialect ignores (sqlite:///x.db?password=...); the URL was
    # checked already, and such a warning would break the one-line errors.
    warnings.filterwarnings("ignore", category=SAWarning)
    warnings.showwarning = one_line_warnings(warnings.showwarning)
    try:
        if getattr(args, "storage", None) is not None:
            parse_storage_url(args.storage)  # refused before anything is written
        elif getattr(args, "storage_required", False):
            raise UsageError(
                f"--storage: expected the sweep's storage URL (or ${STORAGE_VARIABLE})"
            )
        return args.handler(args)
    except (SpaceError, UsageError, SweepMismatch, StorageMismatch, StorageUrlError,
            ResultsUnwritable, ResultsError) as error:  # fmt: skip
        print(f"sweeper: error: {clip(str(error), MAX_ERROR_CHARS)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except api.SweepStopped as stopped:
        return stopped.code
    except DriverBusy as error:
        print(f"sweeper: error: {error}; wait for it or stop it first", file=sys.stderr)
        return 1
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - keep interpreter exit quiet
        return 0
    except KeyboardInterrupt:
        print("\nsweeper: interrupted; run the same command again to resume", file=sys.stderr)
        return 130
    except Exception as error:
        url = getattr(args, "storage", None)
        if url is None or not type(error).__module__.startswith(("sqlalchemy", "optuna")):
            raise
        print(f"sweeper: error: --storage {redact(url)}: {storage_problem(error, url)}",
              file=sys.stderr)  # fmt: skip
        return EXIT_BAD_INPUT


def storage_problem(error: Exception, url: str) -> str:
    """The first line of a storage error, with the URL's secrets masked."""
    text = (str(getattr(error, "orig", None) or error).strip().splitlines() or [""])[0]
    for secret in secrets_of(url):
        text = text.replace(secret, "***")
    return text


class OneLineParser(argparse.ArgumentParser):
    """argparse, with its errors in the one-line shape of every other bad input
    (argparse prints its usage first, which wraps over several lines)."""

    def error(self, message: str) -> NoReturn:
        command = self.prog.removeprefix("sweeper").strip()  # "run", or "" for sweeper itself
        where = f"{command}: " if command else ""
        message = clip(message, MAX_ERROR_CHARS)  # argparse quotes a bad value whole
        self.exit(EXIT_BAD_INPUT, f"sweeper: error: {where}{message} (see {self.prog} --help)\n")


NAME_MAX = 255  # bytes in one file name, on Linux's and macOS's file systems


def folder(value: str) -> Path:
    """A folder flag's value; an empty one would silently mean the current folder."""
    if not value.strip():
        raise argparse.ArgumentTypeError("expected a folder, got an empty string")
    longest = max(len(os.fsencode(part)) for part in Path(value).parts)
    if longest > NAME_MAX:
        raise argparse.ArgumentTypeError(f"expected a folder, got a path with a name of "
                                         f"{longest} bytes (at most {NAME_MAX})")  # fmt: skip
    return Path(value)


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="sweeper",
        description="Reproducible hyperparameter sweeps of RL agents on Gymnasium environments.",
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = commands.add_parser(
        "run",
        help="run or resume a sweep",
        description="Run a sweep (or resume it: the same command again "
        "continues where it stopped), then its leaderboard re-runs.",
    )
    run.add_argument("space", help="a space name from search_spaces/ or a path to a YAML file")
    run.add_argument(
        "--workers",
        type=int,
        default=DEFAULT_WORKERS,
        help="worker processes (default: %(default)s)",
    )
    _side_by_side_flag(
        run,
        "trials each worker trains side by side, with stacked networks (default: "
        + ", ".join(f"{n} for {s}" for s, n in DEFAULT_SIDE_BY_SIDE.items())
        + " sampling; 1 trains one at a time)",
    )
    run.add_argument("--name", help="sweep name (default: the space's name)")
    _sweep_seed_flag(run)
    _time_limit_flag(run, "this run")
    _results_flags(run, storage=True)
    run.set_defaults(handler=cmd_run)

    create = commands.add_parser(
        "create",
        help="create a sweep for workers on other machines, running nothing",
        description="Create a sweep in a shared storage without running any trial: its "
        "tables, its studies, its space. Workers started together afterwards (`sweeper "
        "worker`, a Slurm job array, a Kubernetes Job) only join it. Again on an existing "
        "sweep of the same space, it changes nothing.",
    )
    create.add_argument("space", help="a space name from search_spaces/ or a path to a YAML file")
    create.add_argument("--name", help="sweep name (default: the space's name)")
    _sweep_seed_flag(create)
    create.add_argument(
        "--results",
        type=folder,
        default=Path("results"),
        help="results folder on this machine (default: %(default)s)",
    )
    _storage_flag(create, None)
    create.set_defaults(handler=cmd_create)

    plan = commands.add_parser(
        "plan",
        help="print the resolved space and its trial count",
        description="Validate a space and print it resolved, with the "
        "number of trials; runs nothing.",
    )
    plan.add_argument("space", help="a space name from search_spaces/ or a path to a YAML file")
    _sweep_seed_flag(plan)
    plan.set_defaults(handler=cmd_plan)

    report = commands.add_parser(
        "report",
        help="print a sweep's leaderboard",
        description="Print the leaderboard of a sweep in the shape of "
        "Gülsøy's Table I (or its single-seed search scores before "
        "the re-runs exist).",
    )
    report.add_argument("sweep", nargs="?", help="sweep name, or the space file it was run "
                        "from (default: the most recent)")  # fmt: skip
    report.add_argument("--top", type=int, help="rows to show (default: the space's top N)")
    report.add_argument(
        "--format",
        default="table",
        help=f"output format: {', '.join(FORMATS)} (default: %(default)s)",
    )
    report.add_argument(
        "--compare",
        metavar="SWEEP2",
        help="put a second sweep beside this one, configurations matched on their parameters",
    )
    report.add_argument(
        "--html",
        action="store_true",
        help=f"also write one self-contained page, <sweep>/{PAGE} (draws the plots first)",
    )
    _results_flags(report, storage=True)
    report.set_defaults(handler=cmd_report)

    plot = commands.add_parser(
        "plot",
        help="draw a sweep's plots",
        description="Draw (or redraw) a sweep's PNGs under results/<sweep>/plots/: per-trial "
        "learning curves, the leaderboard, the best curves overlaid, hyperparameter "
        "effects, Optuna's history and parameter importances.",
    )
    plot.add_argument("sweep", nargs="?", help="sweep name, or the space file it was run "
                      "from (default: the most recent)")  # fmt: skip
    _results_flags(plot, storage=True)
    plot.set_defaults(handler=cmd_plot)

    replay = commands.add_parser(
        "replay",
        help="replay a trained trial's greedy policy, optionally as MP4s",
        description="Load a trial's policy (its weights.pt for learners), play greedy "
        "episodes from its evaluation seeds and print their returns; --video films them.",
    )
    replay.add_argument("sweep", help="sweep name, or the folder of one trial (e.g. from train)")
    replay.add_argument("--trial", type=int, help="trial number (required with a sweep name)")
    replay.add_argument(
        "--rerun", action="store_true", help="the trial is a leaderboard re-run (reruns/<N>)"
    )
    replay.add_argument(
        "--member", type=int, help="a member of a PBT population (the trial's own: its best)"
    )
    replay.add_argument("--episodes", type=int, default=5, help="episodes (default: %(default)s)")
    replay.add_argument(
        "--seed", type=int, help="seed of the first episode (default: the trial's eval seed)"
    )
    replay.add_argument(
        "--video",
        action="store_true",
        help="write one MP4 per episode under <sweep>/videos/ (or <trial>/videos/)",
    )
    _results_flags(replay, storage=False)
    replay.set_defaults(handler=cmd_replay)

    train = commands.add_parser(
        "train",
        help="train one agent once, same artifacts as a trial",
        description="Train one agent with one seed, evaluate it "
        "greedily, write the same artifacts as a sweep trial, and print "
        "the evaluation mean.",
    )
    train.add_argument("agent", help=f"one of {', '.join(AGENTS)} (`sweeper list` also shows "
                       "installed ones), or package.module:NAME")  # fmt: skip
    train.add_argument(
        "--set",
        dest="values",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a hyperparameter, e.g. --set lr=5e-4 (repeatable)",
    )
    train.add_argument("--seed", type=int, default=0, help="run seed (default: 0)")
    train.add_argument(
        "--env", default=EnvSpec().id, help="Gymnasium env id (default: %(default)s)"
    )
    train.add_argument(
        "--env-set",
        dest="env_values",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an env keyword, e.g. --env-set enable_wind=true",
    )
    train.add_argument("--steps", type=int, help="env-step budget (default: the agent's)")
    train.add_argument("--episodes", type=int, help="episode budget")
    train.add_argument(
        "--eval-episodes",
        type=int,
        default=100,
        help="greedy evaluation episodes (default: %(default)s)",
    )
    train.add_argument("--out", type=folder, help="output folder (default: results/train/...)")
    train.set_defaults(handler=cmd_train)

    worker = commands.add_parser(
        "worker",
        help="join an existing sweep from this machine",
        description="Run trials of a sweep that `sweeper run SPACE --storage URL` created, "
        "from any machine that reaches the storage. Artifacts go to --results here (share "
        "it between machines to keep every trial's files in one place); scores and "
        "parameters live in the storage.",
    )
    worker.add_argument("sweep", help="the sweep's name (its study in the storage)")
    _storage_flag(worker, None)
    worker.add_argument(
        "--results",
        type=folder,
        default=Path("results"),
        help="where this worker writes artifacts (default: %(default)s)",
    )
    _side_by_side_flag(worker, "trials trained side by side (default: as sweeper run)")
    _time_limit_flag(worker, "this worker")
    worker.set_defaults(handler=cmd_worker)

    listing = commands.add_parser(
        "list",
        help="list search spaces and existing sweeps",
        description="List the shipped search spaces and the sweeps found under the results folder.",
    )
    _results_flags(listing, storage=False)
    listing.set_defaults(handler=cmd_list)
    return parser


def _sweep_seed_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--seed",
        type=int,
        help="the sweep seed, in place of the space's seed (its sampler's draws and every "
        "trial's seeds follow from it); the sweep is then named <space name>_seed<N> "
        "unless --name says otherwise, so runs at several sweep seeds sit side by side",
    )


def _time_limit_flag(parser: argparse.ArgumentParser, who: str) -> None:
    parser.add_argument(
        "--time-limit",
        metavar="DURATION",
        help=f"claim no new trial after this long (2h, 90m, 1h30m, or seconds; default: the "
        f"space's time_limit, else none): the trials running then train to their end, and "
        f"{who} exits with code {STOPPED_AT_TIME_LIMIT} if the sweep has work left; the same "
        "command again resumes it",
    )


def _side_by_side_flag(parser: argparse.ArgumentParser, help: str) -> None:
    """``--side-by-side K``, and ``--population K``, its name before 2026-12-19:
    still taken, with a one-line warning that says the new name."""
    parser.add_argument("--side-by-side", type=int, help=help)
    parser.add_argument("--population", type=int, dest="side_by_side",
                        action=_RenamedFlag, help=argparse.SUPPRESS)  # fmt: skip


class _RenamedFlag(argparse.Action):
    """A flag that was renamed: it sets its new name's value and says the new name."""

    def __call__(self, parser, namespace, values, option_string=None):  # type: ignore[no-untyped-def]
        new = "--" + self.dest.replace("_", "-")
        print(f"sweeper: warning: {option_string} is now {new}; the old name will go",
              file=sys.stderr)  # fmt: skip
        setattr(namespace, self.dest, values)


def _results_flags(parser: argparse.ArgumentParser, *, storage: bool) -> None:
    parser.add_argument(
        "--results",
        type=folder,
        default=Path("results"),
        help="results folder (default: %(default)s)",
    )
    if storage:
        _storage_flag(parser, "the sweep's journal file")


STORAGE_VARIABLE = "SWEEPER_STORAGE"


def _storage_flag(parser: argparse.ArgumentParser, otherwise: str | None) -> None:
    """``--storage URL``, defaulting to ``$SWEEPER_STORAGE`` (where a cluster job
    keeps it out of its command line and script), else ``otherwise``; without
    one (None), a command that needs a storage refuses in ``main``."""
    parser.add_argument(
        "--storage",
        default=os.environ.get(STORAGE_VARIABLE) or None,
        help=f"Optuna storage URL, e.g. postgresql://user@host/db (default: ${STORAGE_VARIABLE}"
        + (f", else {otherwise}" if otherwise else "")
        + "; a password can come from PGPASSWORD or ~/.pgpass)",
    )
    if otherwise is None:
        parser.set_defaults(storage_required=True)


def seeded_space(args: argparse.Namespace) -> Space:
    """The space of ``run``, ``create`` or ``plan``; at ``--seed N``, with N in place of
    its seed and named ``<space name>_seed<N>``."""
    seed = flag(Seed, args.seed, "--seed")
    space = load_space(args.space, workers=getattr(args, "workers", None), seed=seed)
    if seed is None:
        return space
    name = flag(SweepName, f"{space.name}_seed{seed}", "--seed (the sweep's name)")
    return dataclasses.replace(space, name=name)


def named_space(args: argparse.Namespace) -> Space:
    """The space of ``run`` or ``create`` (``seeded_space``), under ``--name`` if given."""
    space = seeded_space(args)
    if args.name is not None:
        space = dataclasses.replace(space, name=flag(SweepName, args.name, "--name"))
    try:
        sweep_dir(args.results, space.name)
    except ValueError as error:
        raise UsageError(f"--name: {error}") from None
    return space


def cmd_run(args: argparse.Namespace) -> int:
    space = named_space(args)
    flag(Workers, args.workers, "--workers")
    flag(SideBySide, args.side_by_side, "--side-by-side")
    time_limit = flag(TimeLimit, args.time_limit, "--time-limit")
    sweep = api.run(space, args.results, storage=args.storage, workers=args.workers,
                    side_by_side=args.side_by_side, progress=None,
                    time_limit=time_limit)  # fmt: skip
    print()
    print(sweep.report())
    print(plot_summary(sweep.plots))
    return 0


def flag(kind: Any, value: Any, name: str) -> Any:
    """A flag's value validated by the schema layer (``sweeper.space.schema``), as a
    space's would be; None stays None (not given). ``UsageError`` naming the flag."""
    if value is None:
        return None
    try:
        return validate(kind, value)
    except ConfigError as error:
        raise UsageError(f"{name}: {error.message}") from None


def cmd_plan(args: argparse.Namespace) -> int:
    space = seeded_space(args)
    print(yaml.safe_dump(space.to_dict(), sort_keys=False).rstrip())
    print(f"trials: {space.trials}")
    if space.seeds_per_trial > 1:
        print(f"search runs: {space.trials * space.seeds_per_trial} ({space.trials} trials x "
              f"{space.seeds_per_trial} seeds side by side, each trial scored on their "
              f"{space.seed_score})")  # fmt: skip
    if space.time_limit is not None:  # a setting of each run, not in the sweep's record
        print(f"time_limit: {format_duration(space.time_limit)} a run of `sweeper run` (no "
              "new trial after it; the same command again resumes)")  # fmt: skip
    if space.pruner.active:  # a search with a max_steps budget (the space checked it)
        rungs = ", ".join(f"{s:,}" for s in space.pruner.checkpoints(space.budget.max_steps))
        print(f"pruner checkpoints: {rungs} env steps ({space.pruner.eval_episodes} greedy "
              "episodes each)")  # fmt: skip
    pbt = space.pbt
    if pbt is not None:
        rounds = (space.budget.max_steps - 1) // pbt.plan.interval
        print(f"pbt: {space.trials} population(s) of {pbt.population} members "
              f"({space.trials * pbt.population} in all), {rounds} rounds, one every "
              f"{pbt.plan.interval:,} env steps")  # fmt: skip
    if space.leaderboard_top:
        print(f"leaderboard re-runs: {space.reruns_text()}")
    return 0


def _open_sweep(args: argparse.Namespace, name: str | None) -> SweepView:
    try:
        return api.open_sweep(name, args.results, storage=args.storage).view
    except ValueError as error:
        raise UsageError(str(error)) from None


def cmd_report(args: argparse.Namespace) -> int:
    flag(Positive, args.top, "--top")
    flag(Literal[FORMATS], args.format, "--format")
    view = _open_sweep(args, args.sweep)
    if args.compare is not None:
        try:
            other = load_sweep(resolve_sweep(args.results, args.compare), None)
        except ValueError as error:
            raise UsageError(f"--compare: {error}") from None
        frame = compare(view, other)
        print(render(frame, args.format, title=compare_title(view, other),
                     sweeps=[view.space.name, other.space.name]))  # fmt: skip
    elif args.format == "table":
        print(render_report(view, top=args.top))
    else:
        kind, frame = result_table(view, args.top)
        meta = ({"interval": intervals.DESCRIPTION, "interval_coverage": intervals.COVERAGE}
                if kind == "leaderboard" else {})  # fmt: skip
        print(render(frame, args.format, title="", sweep=view.space.name, table=kind,
                     status=status_line(view), **meta))  # fmt: skip
    if args.html:
        page = write_page(view, plot_sweep(view))
        # csv, json and markdown keep stdout to their rows
        print(f"page: {page}", file=sys.stdout if args.format == "table" else sys.stderr)
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    print(plot_summary(plot_sweep(_open_sweep(args, args.sweep))))
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    flag(EvalEpisodes, args.episodes, "--episodes")
    flag(bounded(0, MAX_SEED - args.episodes), args.seed, "--seed")  # one seed per episode
    flag(bounded(0, MAX_TRIALS), args.member, "--member")
    given = Path(args.sweep)
    try:
        one_trial = args.trial is None and (given / trial_files.CONFIG).is_file()
    except OSError as error:  # a name too long to look up, say
        raise UsageError(f"sweep: {clip(args.sweep)}: {error.strerror}") from None
    if one_trial:
        # One trial's folder (`sweeper train --out`), anywhere: read as given, but
        # its videos stay under it, symlinks resolved, like a sweep's in its results.
        folder = given
        video_dir = artifacts.inside(given, given / VIDEOS_DIR) if args.video else None
    else:
        if args.trial is None:
            raise UsageError("--trial: expected a trial number (see `sweeper report`)")
        try:
            sweep = resolve_sweep(args.results, args.sweep)
        except ValueError as error:
            raise UsageError(str(error)) from None
        kind = RERUNS if args.rerun else SEARCH
        folder = trial_dir(sweep, kind, args.trial)
        if not folder.is_dir():
            raise UsageError(f"--trial {args.trial}: {folder} does not exist (not finished, "
                             "pruned before its files, or run on another machine)")  # fmt: skip
        videos = f"{'rerun' if args.rerun else 'trial'}-{args.trial}"
        if args.member is not None:
            folder = trial_files.member_dir(folder, args.member)
            videos = f"{videos}-member-{args.member}"
            if not folder.is_dir():
                raise UsageError(
                    f"--member {args.member}: {folder} does not exist (trial "
                    f"{args.trial} is not a PBT population, or has fewer members)"
                )
        video_dir = artifacts.sweep_path(sweep, VIDEOS_DIR, videos) if args.video else None
    if one_trial and args.member is not None:
        raise UsageError("--member: goes with a sweep name and --trial")
    try:
        result = replay(folder, args.episodes, video_dir, args.seed)
    except ReplayError as error:
        raise UsageError(str(error)) from None
    for i, value in enumerate(result.returns):
        line = f"episode {i}: return {value:.2f}"
        if args.seed is None and result.evaluated is not None and i < len(result.evaluated):
            line += f" (its evaluation: {result.evaluated[i]:.2f})"
        print(line)
    mean = sum(result.returns) / len(result.returns)
    print(f"mean over {len(result.returns)} episodes: {mean:.2f}")
    for path in result.videos:
        print(f"video: {path}")
    return 0


def cmd_create(args: argparse.Namespace) -> int:
    space = named_space(args)
    sweep = api.create(space, args.results, storage=args.storage)
    view = sweep.view
    done = sum(1 for t in view.search if finished_in_plan(t))
    print(f"sweep {space.name} in {redact(args.storage)}: {space.trials} search trials "
          f"planned ({done} finished), then leaderboard re-runs: {space.reruns_text()}; record in "
          f"{sweep.folder}")  # fmt: skip
    print(f"start workers on any machine that reaches the storage: sweeper worker "
          f"{space.name} --storage URL (or ${STORAGE_VARIABLE}), or a Slurm array of "
          "deploy/slurm/sweeper-worker.sbatch")  # fmt: skip
    return 0


def cmd_worker(args: argparse.Namespace) -> int:
    started = time.time()
    flag(SideBySide, args.side_by_side, "--side-by-side")
    time_limit = flag(TimeLimit, args.time_limit, "--time-limit")
    flag(SweepName, args.sweep, "sweep")
    try:
        space = space_from_storage(args.sweep, args.storage)
    except StorageUrlError:
        raise  # says --storage itself
    except ValueError as error:
        raise UsageError(f"--storage: {error}") from None
    folder = sweep_dir(args.results, space.name)
    check_writable(folder)
    job = worker_job(space, folder, args.storage, args.side_by_side)
    if time_limit is not None:  # the flag's: a space's time_limit is for `sweeper run`
        job = dataclasses.replace(job, deadline=started + time_limit)
    print(f"worker joining sweep {space.name} on {redact(args.storage)}; artifacts in {folder}")
    code = work_sweep(job)
    if code == 0:
        print(render_report(load_sweep(folder, args.storage)))
    if code == EXIT_TIME_LIMIT:
        print(f"worker stopped at its time limit ({args.time_limit}); the sweep has work left")
    return {EXIT_INTERRUPTED: 130, EXIT_DISK: 1, EXIT_TIME_LIMIT: STOPPED_AT_TIME_LIMIT}.get(
        code, code
    )


def parse_assignments(items: list[str], flag: str) -> dict[str, Any]:
    """``["lr=5e-4", "hidden_sizes=[125, 100]"]`` -> values, read as YAML scalars
    by the same strict loader as space files (no aliases, no duplicate keys)."""
    from sweeper.space import load_yaml

    values: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise UsageError(f"{flag} {show(item)}: expected KEY=VALUE")
        if key.strip() in values:  # as a space file's duplicate key is refused
            raise UsageError(f"{flag} {show(key.strip())}: given twice; give each key once")
        try:
            values[key.strip()] = load_yaml(raw) if raw.strip() else raw
        except yaml.YAMLError:
            values[key.strip()] = raw
    return values


def cmd_train(args: argparse.Namespace) -> int:
    flag(Positive, args.steps, "--steps")
    flag(Positive, args.episodes, "--episodes")
    flag(Seed, args.seed, "--seed")  # the run seed seeds torch and numpy as it is
    flag(EvalEpisodes, args.eval_episodes, "--eval-episodes")
    try:
        spec_agent = get_agent(args.agent)
    except ValueError as error:
        raise UsageError(f"agent: {clip(str(error), 400)}") from None
    values = parse_assignments(args.values, "--set")
    try:
        config = make_config(args.agent, values)
    except ConfigError as error:
        raise UsageError(f"--set {clip(error.key)}: {error.message}") from None
    env, dims = train_env(args)
    problem = spec_agent.memory_problem(config, dims)
    if problem:
        raise UsageError(f"--set: {problem}")
    default = spec_agent.budget_for(env)
    steps = args.steps if args.steps is not None else (None if args.episodes else default.max_steps)
    budget = Budget(max_steps=steps, max_episodes=args.episodes or default.max_episodes)
    spec = TrialSpec(
        agent=args.agent,
        values=config_to_dict(config),
        env=env,
        budget=budget,
        seed=args.seed,
        eval_seed=derive_seed(args.seed, 1),
        eval_episodes=args.eval_episodes,
    )
    folder = re.sub(r"[^\w.-]", "-", args.agent)  # package.module:NAME: no ':' in paths
    out = args.out or Path("results") / "train" / f"{folder}-seed{args.seed}-{_digest(spec)}"
    if (out / trial_files.RESULT).is_file():
        print(f"already trained: {out} (delete it to train again)")
        result = trial_files.read_result(out)
    else:
        check_train_out(out)
        use_one_core()
        print(f"training {args.agent} (seed {args.seed}, {_budget_text(budget)}) -> {out}")
        try:
            result = run_trial(spec, out).to_dict()
        except TrialFailed as failed:  # its agent, its env, its result: nothing was written
            print(f"sweeper: error: training failed: {clip(str(failed), MAX_ERROR_CHARS)}",
                  file=sys.stderr)  # fmt: skip
            return 1
    print(
        f"steps {result['steps']}, episodes {result['episodes']}, "
        f"last-100 training mean {result['train_last100']:.2f}, "
        f"{result['wall_time_s']:.0f} s"
    )
    curves = out / trial_files.CURVES
    if not curves.exists():
        plot_trial(out, curves, f"{args.agent}, seed {args.seed}: {_budget_text(budget)}\n"
                   + params_text(values), threshold=env.solved_threshold)  # fmt: skip
    print(f"learning curves: {curves}")
    if result["eval_mean"] is None:
        print(f"stopped: {result['stop_reason']}; no evaluation")
        return 1
    print(f"greedy evaluation mean over {args.eval_episodes} episodes: {result['eval_mean']:.2f}")
    return 0


def train_env(args: argparse.Namespace) -> tuple[EnvSpec, tuple[int, int]]:
    """``--env`` and ``--env-set``, checked by the rule a space's ``env:`` is checked by."""
    kwargs = parse_assignments(args.env_values, "--env-set")
    try:
        return build_env(validate(EnvDocument, {"id": args.env, "kwargs": kwargs}), (args.agent,))
    except ConfigError as error:
        if error.key.startswith("env.kwargs"):  # a keyword, or the env refusing them
            keyword = clip(error.key.removeprefix("env.kwargs").lstrip("."))
            flag_name = f"--env-set {keyword}" if keyword else "--env-set"
            raise UsageError(f"{flag_name}: {error.message}") from None
        raise UsageError(f"--env {clip(args.env)}: {error.message}") from None


def check_train_out(out: Path) -> None:
    """Refuse, before training, a ``--out`` that would replace something or cannot be
    written: the trial's folder is renamed into place, so an existing path there
    (a file, someone's folder, a device) would be moved aside."""
    if out.exists() or out.is_symlink():
        raise UsageError(f"--out {out}: already exists and is not a finished trial; "
                         "give a new folder")  # fmt: skip
    if not out.name or out.name in (".", ".."):
        raise UsageError(f"--out {out}: expected the path of a new folder")
    try:
        check_writable(out.parent)
    except ResultsUnwritable as error:
        raise UsageError(f"--out: {error}") from None


def _budget_text(budget: Budget) -> str:
    parts = []
    if budget.max_steps:
        parts.append(f"{budget.max_steps} steps")
    if budget.max_episodes:
        parts.append(f"{budget.max_episodes} episodes")
    return " / ".join(parts)


def _digest(spec: TrialSpec) -> str:
    payload = json.dumps(
        [spec.values, spec.env.to_dict(), spec.budget.to_dict(), spec.eval_episodes], sort_keys=True
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:8]


def agent_rows() -> list[dict[str, str]]:
    """This package's agents, then those installed packages register."""
    rows = [{"agent": name, "from": "lunar-sweeper", "what": spec.summary}
            for name, spec in AGENTS.items()]  # fmt: skip
    for name, point in plugins.registered().items():
        where = f"{point.dist.name if point.dist else '?'} ({point.value})"
        if name in AGENTS:
            rows.append({"agent": name, "from": where, "what": "shadowed by lunar-sweeper's own"})
            continue
        try:
            rows.append({"agent": name, "from": where, "what": get_agent(name).summary})
        except ValueError as error:
            rows.append({"agent": name, "from": where, "what": f"unusable: {clip(str(error))}"})
    return rows


def cmd_list(args: argparse.Namespace) -> int:
    rows = []
    for name in available_spaces():
        try:
            space = load_space(name)
            rows.append(
                {
                    "space": name,
                    "agent": ", ".join(space.agents),
                    "sampler": space.sampler,
                    "trials": space.trials,
                    "source": space.source,
                }
            )
        except SpaceError as error:
            rows.append(
                {
                    "space": name,
                    "agent": "?",
                    "sampler": "?",
                    "trials": "?",
                    "source": f"invalid: {error}",
                }
            )
    import pandas as pd

    print("Search spaces (search_spaces/):")
    print(format_table(pd.DataFrame(rows)))
    print("\nAgents (a space's agent:, `sweeper train AGENT`; or package.module:NAME):")
    print(format_table(pd.DataFrame(agent_rows())))
    sweeps = find_sweeps(args.results)
    print(f"\nSweeps in {args.results}/:")
    if not sweeps:
        print("(none yet; start one with `sweeper run SPACE`)")
    for folder in sweeps:
        try:
            view = load_sweep(folder)
            print(f"- {view.folder.name}: {status_line(view).split(': ', 1)[1]}")
        except Exception as error:  # a sweep on another storage, or damaged
            print(f"- {folder.name}: cannot read ({error})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
