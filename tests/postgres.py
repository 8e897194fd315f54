"""A real PostgreSQL server on loopback for the tests, in a temporary folder.

Uses Debian's ``postgresql`` binaries (``make test`` installs the package
where it can); the server runs as the ``postgres`` user when the tests run as
root, since PostgreSQL refuses to run as root. Password authentication is on,
so the tests can check that passwords never leak.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

PASSWORD = "s3cret-pw-do-not-print"


class PostgresUnavailable(RuntimeError):
    pass


def _bin(name: str) -> str:
    found = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}")) or (
        [shutil.which(name)] if shutil.which(name) else []
    )
    if not found:
        raise PostgresUnavailable(
            f"PostgreSQL's {name} is not installed (Debian package postgresql; "
            "`make test` installs it where apt-get can)"
        )
    return found[-1]


def _as_owner(command: list[str]) -> list[str]:
    if os.geteuid() != 0:
        return command
    if shutil.which("runuser") is None:
        raise PostgresUnavailable("running as root without runuser to drop to postgres")
    return ["runuser", "-u", "postgres", "--", *command]


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


class Server:
    def __init__(self, root: Path, options: str = "") -> None:
        self.root = root
        self.options = options  # more server settings, e.g. "-c max_connections=400"
        self.data = root / "data"
        self.port = _free_port()
        self.url = f"postgresql://sweeper:{PASSWORD}@127.0.0.1:{self.port}/sweeps"

    def start(self) -> Server:
        self.root.mkdir(parents=True, exist_ok=True)
        self.root.chmod(0o755)  # the postgres user must reach it
        if os.geteuid() == 0:
            shutil.chown(self.root, "postgres")
        pwfile = self.root / "pw"
        pwfile.write_text("postgres-admin\n")
        if os.geteuid() == 0:
            shutil.chown(pwfile, "postgres")
        self._run([_bin("initdb"), "-D", str(self.data), "-U", "postgres", "-A", "scram-sha-256",
                   f"--pwfile={pwfile}"])  # fmt: skip
        self._run([_bin("pg_ctl"), "-D", str(self.data), "-l", str(self.root / "log"), "-w",
                   "-o", f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 "
                   f"{self.options}",
                   "start"])  # fmt: skip
        admin = {**os.environ, "PGPASSWORD": "postgres-admin"}
        psql = [_bin("psql"), "-h", "127.0.0.1", "-p", str(self.port), "-U", "postgres", "-q"]
        subprocess.run([*psql, "-c", f"CREATE USER sweeper PASSWORD '{PASSWORD}'"],
                       check=True, env=admin, capture_output=True)  # fmt: skip
        subprocess.run([*psql, "-c", "CREATE DATABASE sweeps OWNER sweeper"],
                       check=True, env=admin, capture_output=True)  # fmt: skip
        return self

    def connections(self) -> int:
        """Client connections to the sweeps database now, this one included."""
        import psycopg

        with psycopg.connect(self.url) as conn:
            row = conn.execute("SELECT count(*) FROM pg_stat_activity WHERE datname = 'sweeps'")
            return int(row.fetchone()[0])

    def stop(self) -> None:
        self._run([_bin("pg_ctl"), "-D", str(self.data), "-m", "immediate", "stop"], check=False)
        shutil.rmtree(self.root, ignore_errors=True)

    def _run(self, command: list[str], check: bool = True) -> None:
        done = subprocess.run(_as_owner(command), capture_output=True, text=True)
        if check and done.returncode != 0:
            raise PostgresUnavailable(f"{command[0]} failed: {done.stderr.strip()[-500:]}")


def server_or_skip(options: str = "") -> Iterator[Server]:
    """A fixture's body: a fresh server, or the test skipped saying why there is none."""
    import pytest

    try:
        server = start_server(options)
    except PostgresUnavailable as error:
        pytest.skip(f"no PostgreSQL server for this test: {error}")
    yield server
    server.stop()


def start_server(options: str = "") -> Server:
    """A fresh server in its own folder under /tmp (pytest's are private to root)."""
    server = Server(Path(tempfile.mkdtemp(prefix="sweeper-pg-")), options)
    deadline = time.monotonic() + 60
    while True:
        try:
            return server.start()
        except PostgresUnavailable:
            raise
        except subprocess.CalledProcessError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)
