"""Connections to a database server that is full: wait for a free one, do not fail.

PostgreSQL refuses a client beyond its ``max_connections`` (100 by default;
SQLSTATE 53300: "sorry, too many clients already", or "remaining connection
slots are reserved"). Many workers started at once on a cluster can hit it
(bench/storage_load.py: 27 of 64 workers were refused at the default). A
refused worker waits and tries again, with growing, jittered pauses, for up
to ``SWEEPER_CONNECT_WAIT_S`` seconds (default 600), saying so once on
stderr; then it fails as before, with one line. Every engine of the process
connects through ``patient_connect`` (one SQLAlchemy ``do_connect`` listener
on the Engine class); other errors and other databases are left alone.
"""

from __future__ import annotations

import random
import sys
import time

import sqlalchemy

from sweeper import settings

FULL_STATES = {"53300"}  # too_many_connections
FULL_WORDS = ("too many clients", "remaining connection slots are reserved")
FIRST_PAUSE_S, LONGEST_PAUSE_S = 0.5, 10.0
WAIT_S = settings.CONNECT_WAIT_S


def server_full(error: Exception) -> bool:
    """Whether ``error`` is a server refusing a client for want of connection slots."""
    if getattr(error, "sqlstate", None) in FULL_STATES:
        return True
    text = str(error).lower()
    return any(words in text for words in FULL_WORDS)


def patient_connect(dialect, record, cargs, cparams):
    """A new DBAPI connection, waiting while the server is full (PostgreSQL only)."""
    if dialect.name != "postgresql":
        return None  # SQLAlchemy connects as usual
    deadline = time.monotonic() + WAIT_S
    pause, said = FIRST_PAUSE_S, False
    while True:
        try:
            return dialect.connect(*cargs, **cparams)
        except dialect.loaded_dbapi.OperationalError as error:
            wait = pause * random.uniform(0.5, 1.5)  # workers refused together spread out
            if not server_full(error) or time.monotonic() + wait > deadline:
                raise
            if not said:
                print(f"sweeper: warning: the database server has no free connection; "
                      f"waiting for one (up to {WAIT_S:.0f} s, "
                      f"SWEEPER_CONNECT_WAIT_S)", file=sys.stderr, flush=True)  # fmt: skip
                said = True
            time.sleep(wait)
            pause = min(2 * pause, LONGEST_PAUSE_S)


if not sqlalchemy.event.contains(sqlalchemy.engine.Engine, "do_connect", patient_connect):
    sqlalchemy.event.listen(sqlalchemy.engine.Engine, "do_connect", patient_connect)
