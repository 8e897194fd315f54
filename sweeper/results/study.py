"""Optuna plumbing chosen by name: storages, samplers and pruners, in one place.

The default storage is an Optuna journal file inside the sweep's results
folder: several processes append to it safely (SQLite locks under parallel
writers). ``--storage URL`` takes any Optuna RDB URL, e.g. PostgreSQL.
"""

from __future__ import annotations

import functools
import os
import sys
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import optuna
import sqlalchemy
from optuna.storages import BaseStorage, RDBStorage
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import ArgumentError

from sweeper.results import (
    connections,  # noqa: F401 - every engine waits for a free slot
    pareto,
)
from sweeper.results.journal import open_journal, read_around
from sweeper.results.layout import JOURNAL_FILE
from sweeper.results.locks import database_lock, unpooled_engine
from sweeper.space.model import Pruner

SEARCH, RERUNS = "search", "reruns"

optuna.logging.set_verbosity(optuna.logging.WARNING)


def open_storage(url: str | None, sweep_dir: Path) -> BaseStorage:
    """The sweep's storage: its journal file by default, or the RDB at ``url``."""
    if url is None:
        return open_journal(sweep_dir / JOURNAL_FILE)
    return _database(url)


@functools.cache
def _database(url: str) -> RDBStorage:
    """One storage (one connection pool) per database URL and process.

    Every RDBStorage holds a pool of connections until the garbage collector
    finds it, so a driver that opened one per progress refresh held dozens of
    connections at once, and a few sweeps exhausted PostgreSQL's 100.

    It never creates Optuna's tables: only ``create_tables`` does, once, when a
    sweep is created. Many workers starting at once on a database without them
    would race to create them (optuna pull requests 1536 and 1600), and a reader
    must not write.

    Optuna's storage writes even when told to skip creating tables: it inserts
    its version row and stamps its schema revision if they are missing. So the
    tables count as there only once they are stamped, which their creator does
    last; a process that opened them between their creation and the stamp would
    race the creator for both rows, and one of the two would fail (in CI, a
    test polling for a sweep made ``sweeper run``, its creator, fail so).

    A SQLite file must be there: connecting to a missing one would create it,
    empty (``check_sqlite_file``)."""
    parse_storage_url(url)
    check_sqlite_file(url)
    if not _stamped(unpooled_engine(url)):
        raise NoSweepsHere(
            f"--storage {redact(url)}: the database holds no sweeps yet (Optuna's tables "
            "are missing); create one first with `sweeper create SPACE --storage URL`"
        )
    pool = {} if url.startswith("sqlite") else POOL
    return RDBStorage(url, skip_table_creation=True, engine_kwargs=pool)


def _stamped(engine: sqlalchemy.Engine) -> bool:
    """Whether Optuna's tables are there and stamped with their schema revision."""
    if not sqlalchemy.inspect(engine).has_table("alembic_version"):
        return False
    with engine.connect() as connection:
        stamp = connection.execute(sqlalchemy.text("SELECT version_num FROM alembic_version"))
        return stamp.first() is not None


# A process keeps one connection open between its storage calls; its heartbeat
# thread opens a second only while it stamps, as does a claim's advisory lock
# while it waits and claims. SQLAlchemy's default pool keeps up to five open:
# 3 connections per worker at peak against 2 (bench/storage_load.py, 16
# workers: 48 against 33; docs/CLUSTER.md).
POOL = {"pool_size": 1, "max_overflow": 8}


def create_tables(url: str) -> None:
    """Create Optuna's tables in the database at ``url``, if they are missing.

    On PostgreSQL this happens under an advisory lock, so several ``sweeper run``
    or ``sweeper create`` commands started together on an empty database do not
    race (Optuna creates its tables, then inserts its version row and stamps its
    schema revision, each of which two processes can do at once).

    A SQLite file is made here if it is missing, and must be writable
    (``check_sqlite_file``)."""
    parse_storage_url(url)  # what the command line checks first, for the API too
    check_sqlite_file(url, writes=True)
    with database_lock(url, "sweeper:tables"):
        RDBStorage(url).engine.dispose()


def read_storage(url: str | None, sweep_dir: Path) -> BaseStorage:
    """The sweep's storage, for a command that only reads it (report, plot, list).

    A damaged journal is read around, in memory, and said so on stderr: a
    reader never writes, and the next ``sweeper run`` repairs the file."""
    if url is not None:
        return _database(url)
    storage, damage = read_around(sweep_dir / JOURNAL_FILE)
    if damage is not None:
        print(f"sweeper: warning: {damage.path}: {damage.where()} (damaged); "
              "read without them (`sweeper run` sets them aside)",
              file=sys.stderr)  # fmt: skip
    return storage


class StorageUrlError(ValueError):
    """A ``--storage`` URL that cannot be used; the message never shows its password."""


class NoSweepsHere(StorageUrlError):
    """A database that no sweep was ever created in."""


def sqlite_file(url: str) -> Path | None:
    """The file a SQLite URL names; None for another database, one in memory, or
    a ``file:`` URI (SQLite's own options then say how it is opened)."""
    parsed = _parse(url)
    database = parsed.database
    if parsed.get_backend_name() != "sqlite" or database in (None, "", ":memory:"):
        return None
    return None if database.startswith("file:") else Path(database)


def check_sqlite_file(url: str, *, writes: bool = False) -> None:
    """Refuse a SQLite file that cannot serve: a missing one (connecting would
    create it, empty) unless ``writes`` (a sweep is being created: SQLite makes
    the file, in a folder that must exist), or, for ``writes``, one SQLite could
    only read. SQLite opens a read-only file without a word, and Optuna reports
    its first failed write as "invalid data in the commit"; SQLite also writes a
    journal beside the file, so its folder must be writable too. Other storages
    pass."""
    path = sqlite_file(url)
    if path is None:
        return
    if path.is_dir():
        raise StorageUrlError(f"--storage: {path} is a folder, not a SQLite database file")
    if not path.exists():
        if not writes:
            raise StorageUrlError(
                f"--storage: {path} does not exist (a SQLite database is made by `sweeper "
                "create SPACE --storage URL` or `sweeper run`)"
            )
        if not path.parent.is_dir():
            raise StorageUrlError(f"--storage: the folder {path.parent} of {path.name} does "
                                  "not exist (SQLite makes the file, not its folder)")  # fmt: skip
    if not writes:
        return
    if path.exists():
        try:
            os.close(os.open(path, os.O_RDWR))  # opened only: nothing is written
        except OSError as error:
            raise StorageUrlError(f"--storage: {path} is read-only ({error.strerror}); a "
                                  "sweep writes its trials there") from None  # fmt: skip
    folder = path.parent
    if not os.access(folder, os.W_OK | os.X_OK):
        ro = os.statvfs(folder).f_flag & os.ST_RDONLY
        why = "Read-only file system" if ro else "Permission denied"
        raise StorageUrlError(f"--storage: the folder {folder} of {path.name} is read-only "
                              f"({why}); SQLite writes its journal beside the file")  # fmt: skip


# What to install for a database when its default driver is missing.
DRIVERS = {
    "postgresql": "`pip install 'psycopg[binary]'`",
    "mysql": "`pip install pymysql` and a mysql+pymysql:// URL",
}
# Words that mark a query parameter as a secret (libpq's password, sslpassword...).
SECRET_WORDS = ("password", "secret", "token")


def parse_storage_url(url: str) -> URL:
    """``url`` parsed by SQLAlchemy, the parser the storage itself will use, and
    checked for a database driver that can be loaded. ``StorageUrlError`` otherwise."""
    parsed = _parse(url)
    try:
        parsed.get_dialect().import_dbapi()
    except ImportError as error:
        hint = DRIVERS.get(parsed.get_backend_name(), "install the database's Python driver")
        raise StorageUrlError(
            f"--storage: {parsed.drivername} needs a database driver that is not installed "
            f"({error}); {hint}"
        ) from None
    except (ArgumentError, ValueError) as error:  # no such dialect
        raise StorageUrlError(f"--storage: {error}") from None
    if parsed.get_backend_name() == "sqlite" and parsed.database in (None, "", ":memory:"):
        raise StorageUrlError("--storage: a SQLite database in memory ends with its process, "
                              "and a sweep's workers are processes of their own; give a "
                              "file, sqlite:///path/sweep.db")  # fmt: skip
    return parsed


def _parse(url: str) -> URL:
    """``url`` parsed. An unencoded '@' in the password would make SQLAlchemy split
    the URL at the first '@' and take the rest of the password for the host name
    (and print it in every error), so that is refused, as is anything it cannot
    parse; the message never repeats the URL."""
    try:
        parsed = make_url(url)
    except (ArgumentError, ValueError):
        raise StorageUrlError(
            "--storage: expected a URL like postgresql://user:password@host/db"
        ) from None
    if "@" in (parsed.host or ""):
        raise StorageUrlError(
            "--storage: the URL has more than one '@'; write an '@' in the password as %40"
        )
    return parsed


def _secret_keys(parsed: URL) -> list[str]:
    """Query parameters that carry a secret: by name (``password``, ``sslpassword``),
    or by what they hold (``options=-c password=...``)."""

    def secret(text: str) -> bool:
        return any(word in text.lower() for word in SECRET_WORDS)

    return [
        key
        for key, value in parsed.query.items()
        if secret(key) or any(secret(v) for v in ([value] if isinstance(value, str) else value))
    ]


def redact(url: str | None) -> str:
    """A storage URL fit to print or store: its password (in the user part or in the
    query) replaced by ***.

    >>> redact("postgresql://me:secret@db:5432/sweeps")
    'postgresql://me:***@db:5432/sweeps'
    >>> redact("postgresql://:secret@db/sweeps?password=secret&sslmode=require")
    'postgresql://:***@db/sweeps?password=***&sslmode=require'
    """
    if url is None:
        return f"journal file ({JOURNAL_FILE})"
    try:
        parsed = _parse(url)
    except StorageUrlError:
        return "(a storage URL that cannot be parsed)"
    secret = dict.fromkeys(_secret_keys(parsed), "***")
    shown = parsed.update_query_dict(secret).render_as_string(hide_password=True)
    return shown.replace("=%2A%2A%2A", "=***")  # the query's ***, as the user part shows it


def secrets_of(url: str) -> list[str]:
    """The secrets a URL holds (its password, secret query values), to mask in text
    that a driver produced from it."""
    try:
        parsed = _parse(url)
    except StorageUrlError:
        return [url]
    found = [parsed.password] if parsed.password else []
    for key in _secret_keys(parsed):
        value = parsed.query[key]
        found.extend([value] if isinstance(value, str) else value)
    return [s for s in found if s]


class StorageMismatch(ValueError):
    """A sweep opened with a storage other than the one it lives in."""


def storage_record(url: str | None) -> str | None:
    """What a sweep records of its storage: None for its journal file, else the
    URL with any password replaced by ***."""
    return None if url is None else redact(url)


def _identity(url: str) -> str:
    """Which database ``url`` names, whatever password it carries (none, the real
    one, or ***): a worker whose password comes from PGPASSWORD opens the same
    sweep as the URL that created it."""
    parsed = _parse(url)
    kept = {k: v for k, v in parsed.query.items() if k not in _secret_keys(parsed)}
    bare = URL.create(parsed.drivername, parsed.username, None, parsed.host, parsed.port,
                      parsed.database, kept)  # fmt: skip
    return bare.render_as_string(hide_password=False)


def resolve_storage(recorded: str | None, given: str | None, where: Path) -> str | None:
    """The storage URL to open a sweep with, given what it recorded at creation.

    Without ``--storage``, a sweep on a password-free URL is reopened from the
    record; one whose password was redacted needs the URL again."""
    if given is None:
        if recorded is not None and "***" in recorded:
            raise StorageMismatch(f"{where} lives in {recorded}; pass --storage with the full URL")
        return recorded
    if recorded is None or _identity(given) != _identity(recorded):
        raise StorageMismatch(
            f"{where} was created with storage {recorded or redact(None)}, not {redact(given)}"
        )
    return given


def study_name(sweep: str, phase: str) -> str:
    return sweep if phase == SEARCH else f"{sweep}:{phase}"


def make_sampler(
    name: str,
    seed: int,
    grid: dict[str, list] | None = None,
    settings: Mapping[str, Any] | None = None,
    objectives: pareto.Objectives = (),
) -> optuna.samplers.BaseSampler:
    """Optuna's own sampler by name, seeded, with a space's ``settings`` for it
    (``sweeper.space.schema.SAMPLER_SETTINGS``). TPE runs with ``constant_liar``,
    so that parallel workers treat each other's running trials as bad and do not
    pick the same point; Optuna's GP and CMA-ES samplers have no such option (CMA-ES
    draws a generation's points apart by itself). QMC scrambles its sequence with
    ``seed``. A sampler's notices (experimental, independent sampling of a
    parameter it does not model) are not the user's concern: the space refused
    what it cannot draw. With ``objectives`` (a multi-objective search), NSGA-II
    and TPE draw on the trials' objective vectors (``pareto.ManyObjectives``);
    random, grid and QMC draw as ever."""
    sampler = _sampler(name, seed, grid, dict(settings or {}))
    if objectives and name in ("nsga2", "tpe"):
        return pareto.ManyObjectives(sampler, objectives)
    return sampler


def _sampler(name: str, seed: int, grid: dict[str, list] | None,
             options: dict[str, Any]) -> optuna.samplers.BaseSampler:  # fmt: skip
    if name == "nsga2":
        return optuna.samplers.NSGAIISampler(seed=seed, **options)
    if name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    if name == "grid":
        return optuna.samplers.GridSampler(grid or {}, seed=seed)
    if name == "tpe":
        return optuna.samplers.TPESampler(seed=seed, constant_liar=True, **options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        if name == "cmaes":
            return optuna.samplers.CmaEsSampler(seed=seed, warn_independent_sampling=False,
                                                **options)  # fmt: skip
        if name == "gp":
            return optuna.samplers.GPSampler(seed=seed, warn_independent_sampling=False,
                                             **options)  # fmt: skip
        if name == "qmc":
            return optuna.samplers.QMCSampler(seed=seed, scramble=options.pop("scramble", True),
                                              warn_asynchronous_seeding=False,
                                              warn_independent_sampling=False,
                                              **options)  # fmt: skip
    raise ValueError(f"unknown sampler {name!r}")


def point_sampler(
    point: dict[str, Any], rest: optuna.samplers.BaseSampler | None = None
) -> optuna.samplers.BaseSampler:
    """A sampler that gives every parameter of ``point`` its value there (``points:``,
    ``enqueue:``) and draws any other from ``rest``: Optuna's PartialFixedSampler
    (its experimental notice is not the user's concern)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.PartialFixedSampler(
            point, rest or optuna.samplers.RandomSampler(seed=0)
        )


def make_pruner(pruner: Pruner) -> optuna.pruners.BasePruner:
    """Optuna's own pruner for a space's ``Pruner``. Trials report a greedy
    evaluation only at the pruner's checkpoints (``Pruner.checkpoints``), so the
    median pruner checks at every report (its interval is the checkpoints')."""
    s = dict(pruner.settings)
    if pruner.name == "none":
        return optuna.pruners.NopPruner()
    if pruner.name == "median":
        return optuna.pruners.MedianPruner(
            n_startup_trials=s["n_startup_trials"], n_warmup_steps=s["n_warmup_steps"],
            interval_steps=1, n_min_trials=s["n_min_trials"],
        )  # fmt: skip
    if pruner.name == "successive_halving":
        return optuna.pruners.SuccessiveHalvingPruner(
            min_resource=s["min_resource"], reduction_factor=s["reduction_factor"],
            min_early_stopping_rate=s["min_early_stopping_rate"],
            bootstrap_count=s["bootstrap_count"],
        )  # fmt: skip
    if pruner.name == "hyperband":
        return optuna.pruners.HyperbandPruner(
            min_resource=s["min_resource"], max_resource=s["max_resource"],
            reduction_factor=s["reduction_factor"], bootstrap_count=s["bootstrap_count"],
        )  # fmt: skip
    raise ValueError(f"unknown pruner {pruner.name!r}")
