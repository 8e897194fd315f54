"""The numbers a user may set through the environment, read once, at import:

    SWEEPER_HEARTBEAT_S     how often a worker stamps the trials it runs (20; 0.1 at least)
    SWEEPER_GRACE_S         how long a trial may go unstamped before its worker
                            is taken for dead (120; more than the heartbeat)
    SWEEPER_MAX_DEATHS      attempts a trial gets while its workers keep dying (10)
    SWEEPER_PROGRESS_S      seconds between plain progress lines (60; 0.1 at least)
    SWEEPER_CONNECT_WAIT_S  how long a connection waits for a full server (600)

A value that is not a finite number in its range is one line on stderr and
exit 2 before anything runs: a NaN grace would never find a dead worker.
"""

from __future__ import annotations

import math
import os
import sys
from typing import NoReturn

from agents.validation import show


def environment_number(name: str, default: float, *, minimum: float, strict: bool = False,
                       integer: bool = False) -> float:  # fmt: skip
    """``name``'s value from the environment (``default`` when unset or empty), at
    least ``minimum`` (above it, if ``strict``)."""
    text = os.environ.get(name, "").strip()
    if not text:
        return default
    try:
        value: float | None = int(text) if integer else float(text)
    except ValueError:
        value = None
    if value is None or not math.isfinite(value) or value < minimum or (
            strict and value == minimum):  # fmt: skip
        kind = "an integer" if integer else "a number of seconds"
        bound = f"above {minimum:g}" if strict else f"of at least {minimum:g}"
        refuse(f"{name}={show(text)}: expected {kind} {bound}")
    return value


def refuse(message: str) -> NoReturn:
    print(f"sweeper: error: {message}", file=sys.stderr)
    raise SystemExit(2)


# A beat or a progress line more often than ten times a second would be a busy loop of writes.
HEARTBEAT_S = environment_number("SWEEPER_HEARTBEAT_S", 20.0, minimum=0.1)
GRACE_S = environment_number("SWEEPER_GRACE_S", 120.0, minimum=0.0, strict=True)
if GRACE_S <= HEARTBEAT_S:
    refuse(f"SWEEPER_GRACE_S ({GRACE_S:g} s) must be longer than SWEEPER_HEARTBEAT_S "
           f"({HEARTBEAT_S:g} s): a worker would be taken for dead between its beats")  # fmt: skip
MAX_DEATHS = int(environment_number("SWEEPER_MAX_DEATHS", 10, minimum=1, integer=True))
PROGRESS_S = environment_number("SWEEPER_PROGRESS_S", 60.0, minimum=0.1)
CONNECT_WAIT_S = environment_number("SWEEPER_CONNECT_WAIT_S", 600.0, minimum=0.0)
