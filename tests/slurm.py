"""A real single-node Slurm cluster on this machine for the tests, in a temporary folder.

Uses Debian's ``slurmctld``, ``slurmd``, ``slurm-client`` and ``munge`` packages
(``make test`` installs them where it can). The daemons run as root (``slurmd``
must, to start jobs as their users), on free loopback ports, with their own
``slurm.conf`` and munge key, so nothing of the machine's own Slurm, if any, is
touched. The node offers more CPUs than the machine has (``config_overrides``),
so that an array of several one-core workers runs at once on two cores, and
as much memory as the template asks of each (memory is not a consumable here).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import tempfile
import time
from pathlib import Path

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "sinfo", "squeue", "scancel")


class SlurmUnavailable(RuntimeError):
    pass


def _program(name: str) -> str:
    found = shutil.which(name) or shutil.which(name, path="/usr/sbin:/sbin")
    if found is None:
        raise SlurmUnavailable(
            f"{name} is not installed (Debian packages slurmctld, slurmd, slurm-client, "
            "munge; `make test` installs them where apt-get can)"
        )
    return found


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


CONF = """\
ClusterName=sweeper-test
SlurmctldHost={host}(127.0.0.1)
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
AuthInfo=socket={root}/munge.socket
CredType=cred/munge
StateSaveLocation={root}/state
SlurmdSpoolDir={root}/spool
SlurmctldPidFile={root}/slurmctld.pid
SlurmdPidFile={root}/slurmd.pid
SlurmctldLogFile={root}/slurmctld.log
SlurmdLogFile={root}/slurmd.log
SlurmctldPort={ctld_port}
SlurmdPort={slurmd_port}
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
JobCompType=jobcomp/none
SchedulerType=sched/builtin
SelectType=select/cons_tres
SelectTypeParameters=CR_CPU
MpiDefault=none
ReturnToService=2
SlurmdParameters=config_overrides
NodeName={host} NodeAddr=127.0.0.1 CPUs={cpus} RealMemory={memory} State=UNKNOWN
PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP
"""


class Cluster:
    def __init__(self, root: Path, cpus: int) -> None:
        self.root = root
        self.conf = root / "slurm.conf"
        self.cpus = cpus
        self.env = {**os.environ, "SLURM_CONF": str(self.conf)}

    def start(self) -> Cluster:
        if os.geteuid() != 0:
            raise SlurmUnavailable("slurmd must run as root to start jobs, and these tests do not")
        programs = {name: _program(name) for name in (*DAEMONS, *CLIENTS)}
        self.root.chmod(0o755)  # munge wants its socket's folder reachable
        for part in ("state", "spool"):
            (self.root / part).mkdir()
        key = self.root / "munge.key"
        key.write_bytes(os.urandom(1024))
        key.chmod(0o600)
        host = socket.gethostname().split(".")[0]
        self.conf.write_text(CONF.format(host=host, root=self.root, cpus=self.cpus,
                                         memory=self.cpus * 6 * 1024, ctld_port=_free_port(),
                                         slurmd_port=_free_port()))  # fmt: skip
        self._run([programs["munged"], "--force", f"--socket={self.root}/munge.socket",
                   f"--key-file={key}", f"--log-file={self.root}/munged.log",
                   f"--pid-file={self.root}/munged.pid",
                   f"--seed-file={self.root}/munged.seed"])  # fmt: skip
        self._run([programs["slurmctld"], "-f", str(self.conf)])
        self._run([programs["slurmd"], "-f", str(self.conf)])
        deadline = time.monotonic() + 60
        while self.node_state() not in ("idle", "mixed"):
            if time.monotonic() > deadline:
                raise SlurmUnavailable(f"the node never came up: {self.logs()}")
            time.sleep(0.5)
        return self

    def node_state(self) -> str:
        done = subprocess.run(["sinfo", "-h", "-o", "%T"], env=self.env, capture_output=True,
                              text=True)  # fmt: skip
        return done.stdout.strip().rstrip("*")

    def sbatch(self, script: Path, *args: str, env: dict[str, str], cwd: Path,
               timeout: float) -> subprocess.CompletedProcess:  # fmt: skip
        """Submit ``script`` and wait for all of its tasks (``sbatch --wait``)."""
        return subprocess.run(["sbatch", "--wait", *args, str(script)],
                              env={**env, "SLURM_CONF": str(self.conf)}, cwd=cwd,
                              capture_output=True, text=True, timeout=timeout)  # fmt: skip

    def logs(self) -> str:
        return " | ".join(
            f"{name}: {path.read_text()[-400:]}"
            for name in ("slurmctld.log", "slurmd.log")
            if (path := self.root / name).exists()
        )

    def stop(self) -> None:
        subprocess.run(["scancel", "--full", "--user=root"], env=self.env, capture_output=True)
        for daemon in ("slurmd", "slurmctld", "munged"):
            pidfile = self.root / f"{daemon}.pid"
            with contextlib.suppress(OSError, ValueError):
                os.kill(int(pidfile.read_text()), 15)
        time.sleep(0.5)
        shutil.rmtree(self.root, ignore_errors=True)

    def _run(self, command: list[str]) -> None:
        done = subprocess.run(command, env=self.env, capture_output=True, text=True)
        if done.returncode != 0:
            raise SlurmUnavailable(f"{Path(command[0]).name} failed: {done.stderr.strip()[-400:]}")


def start_cluster(cpus: int = 8) -> Cluster:
    """A fresh cluster in its own folder under /tmp; ``stop()`` ends its daemons."""
    cluster = Cluster(Path(tempfile.mkdtemp(prefix="sweeper-slurm-")), cpus)
    try:
        return cluster.start()
    except BaseException:
        cluster.stop()
        raise
