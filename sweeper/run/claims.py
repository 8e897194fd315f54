"""Which trials a worker runs, and what happens to trials that did not finish.

Every planned trial owns a *slot* 0..N-1. A worker claims under the sweep's
lock: queued trials first (retries, re-runs, interrupted trials), and a new
trial only while fewer than N slots are taken, so a sweep ends with exactly
its planned number of trials, whatever crashed on the way. Seeds and labels
("exp 13 trial 10") come from the slot, not from Optuna's trial number, which
retries advance.

A trial that does not finish is settled here:

- it failed (an exception): FAIL, and queued once more with the same
  parameters, seed and slot; a retry that fails again stays failed;
- its worker died (SIGKILL, a lost machine): found by its stale heartbeat,
  or at once by the local driver; up to ten attempts in all (MAX_ATTEMPTS).
  A worker of this machine whose process still runs is never taken for dead,
  however long its heartbeat is silent: the machine was suspended, or the
  worker stopped (Ctrl-Z, ``scontrol suspend``), and it goes on when woken;
- it was interrupted (Ctrl-C, a full disk): FAIL, and queued again without
  spending its retry.

Failed trials that handed their slot on carry ``counted: False``.
"""

from __future__ import annotations

import functools
import math
import os
import socket
import time
from pathlib import Path

import optuna
from optuna.exceptions import UpdateFinishedTrialError
from optuna.trial import FrozenTrial, TrialState

from sweeper import settings
from sweeper.results.standing import counts_towards_plan
from sweeper.run.phases import Phase, quiet_sampler
from sweeper.run.trial import TrialSpec

Claim = tuple[optuna.Trial, TrialSpec]
# How often a worker stamps the trials it runs, and how long a RUNNING trial
# may go unstamped before it counts as its worker's death (``sweeper.settings``).
# Raise the grace on machines whose clocks drift apart; the tests lower both.
HEARTBEAT_S, GRACE_S = settings.HEARTBEAT_S, settings.GRACE_S
CARRIED = ("slot", "seed", "label", "source_trial", "rank", "run", "retry_of", "attempt")


def worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def claim_batch(
    study: optuna.Study,
    phase: Phase,
    size: int,
    quota: int | None = None,
    memory_limit: int | None = None,
    *,
    holding_nothing: bool = True,
) -> list[Claim]:
    """Up to ``size`` trials to run together, or [] when nothing is claimable now.

    Queued trials come first; a retry is claimed on its own, so a trial that
    failed cannot take a population down with it: only by a worker that trains
    nothing else (``holding_nothing``), and then nothing else with it. At most ``quota``
    trials are claimed while the worker has a quota left (see ``WorkerJob``);
    ``memory_limit`` bounds the memory of the batch (``Phase.memory``). At least one
    trial is claimed while any is claimable. Stale trials of dead workers are
    settled first.
    """
    claims: list[Claim] = []
    memory = 0
    with phase.lock():
        recover_stale(study)
        trials = study.get_trials(deepcopy=False)
        waiting = [t for t in trials if t.state == TrialState.WAITING]  # asked in this order
        counted = [t for t in trials if counts_towards_plan(t)]
        taken = len(counted)
        # New trials take the lowest free slots: a trial that died while being
        # claimed frees its slot, so the taken ones need not be 0..taken-1.
        used = {t.user_attrs["slot"] for t in counted if "slot" in t.user_attrs}
        free = [s for s in range(phase.planned_new) if s not in used]
        left = len(waiting) + max(0, phase.planned_new - taken)
        if left == 0 or (waiting and not holding_nothing and "retry_of" in waiting[0].user_attrs):
            return []  # Optuna hands out the first queued trial first: the retry waits
        size = max(1, min(size, left, quota or left))
        while len(claims) < size:
            slot: int | None = None
            if waiting:
                retry = "retry_of" in waiting[0].user_attrs
                if retry and claims:
                    break  # the retry goes alone, next time
                waiting.pop(0)
            elif taken < phase.planned_new and free:
                retry, slot, taken = False, free.pop(0), taken + 1
            else:
                break
            claims.append(_claim_one(study, phase, slot))
            memory += phase.memory(claims[-1][1])
            if retry or (memory_limit is not None and memory >= memory_limit):
                break
    return claims


def _claim_one(study: optuna.Study, phase: Phase, slot: int | None) -> Claim:
    """Ask for one trial (the first queued one, if any) and draw its parameters.
    ``slot`` is None for a queued trial, which carries its own."""
    study.sampler = phase.sampler(slot or 0)
    try:
        trial = study.ask()
        stamp(trial)
        if "retry_of" in trial.user_attrs:
            carry_sampler_attrs(study, trial, trial.user_attrs["retry_of"])
        # Parameters are drawn inside the lock: TPE's constant liar must see them.
        return trial, phase.trial_spec(trial, slot=slot)
    finally:
        study.sampler = quiet_sampler()


def carry_sampler_attrs(study: optuna.Study, retry: optuna.Trial, number: int) -> None:
    """A retry takes the sampler's records of the trial it retries (NSGA-II's and
    CMA-ES's generation...), which its fixed parameters never made it draw: so its
    result counts where the first attempt's would have."""
    storage = study._storage
    first = storage.get_trial(storage.get_trial_id_from_study_id_trial_number(
        study._study_id, number))  # fmt: skip
    has = storage.get_trial(retry._trial_id).system_attrs
    for key, value in first.system_attrs.items():
        if key != "fixed_params" and key not in has:
            storage.set_trial_system_attr(retry._trial_id, key, value)


def stamp(trial: optuna.Trial) -> None:
    """Record which worker runs the trial (its name, and which process of which
    machine it is: ``process_identity``), and that it is alive now."""
    trial.set_user_attr("worker", worker_id())
    me = process_identity(os.getpid())
    if me is not None:
        trial.set_user_attr("process", me)
    trial.set_user_attr("heartbeat", time.time())


def last_sign_of_life(trial: FrozenTrial) -> float:
    beat = trial.user_attrs.get("heartbeat")
    if beat is not None:
        return float(beat)
    return trial.datetime_start.timestamp() if trial.datetime_start else 0.0


def silent(trial: FrozenTrial, now: float) -> bool:
    """Whether the trial's worker counts as dead for want of a heartbeat: none
    for GRACE_S, and not a process of this machine that still runs."""
    return now - last_sign_of_life(trial) > GRACE_S and worker_here(trial) is not True


def worker_here(trial: FrozenTrial) -> bool | None:
    """Whether the trial's worker is a process of this machine that still runs:
    True; False, it ran here and is gone; None, it ran elsewhere (another
    machine, container or boot), or /proc cannot tell."""
    recorded, machine = trial.user_attrs.get("process"), this_machine()
    if recorded is None or machine is None or not recorded.startswith(f"{machine}/"):
        return None
    return process_identity(int(recorded.split("/")[2])) == recorded


def process_identity(pid: int) -> str | None:
    """Which running process ``pid`` is, never to be given to another: this boot
    of the kernel, the pid namespace (``this_machine``), the pid and when it
    started (clock ticks since boot), so a pid the kernel hands on, or the same
    pid in another container, is not taken for it. None for a zombie, a pid
    that is gone, or where /proc cannot tell (not Linux, a restricted sandbox)."""
    machine, fields = this_machine(), _stat(pid)
    if machine is None or fields is None or fields[0] in ENDED:
        return None
    return f"{machine}/{pid}/{fields[19]}"  # field 22: its start


@functools.cache
def this_machine() -> str | None:
    """This boot of the kernel and this pid namespace, where a pid names one
    process (a process keeps both for life), or None if /proc cannot tell."""
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
        namespace = os.stat("/proc/self/ns/pid").st_ino
    except OSError:
        return None
    return f"{boot}/{namespace}"


ENDED = ("Z", "X")  # a process's state once it no longer runs: zombie, dead


def _stat(pid: int) -> list[str] | None:
    """Process ``pid``'s /proc stat from field 3 (its state) on, or None if unreadable."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[-1].split()
    except OSError:
        return None


def recover_stale(study: optuna.Study, now: float | None = None) -> int:
    """Settle RUNNING trials whose worker stopped stamping them (``silent``). Under the lock."""
    now = time.time() if now is None else now
    stale = [t for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
             if silent(t, now)]  # fmt: skip
    for trial in stale:
        quiet = now - last_sign_of_life(trial)
        settle(study, trial, f"worker {trial.user_attrs.get('worker', '?')} silent for "
               f"{quiet:.0f} s (no heartbeat)", kind="died")  # fmt: skip
    return len(stale)


def recover_worker(study: optuna.Study, phase: Phase, worker: str, reason: str, *,
                   kind: str = "died") -> int:  # fmt: skip
    """Settle every RUNNING trial of one worker that is known to have ended."""
    with phase.lock():
        mine = [
            t
            for t in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,))
            if t.user_attrs.get("worker") == worker
        ]
        for trial in mine:
            settle(study, trial, reason, kind=kind)
    return len(mine)


def recover_dead(study: optuna.Study, phase: Phase) -> int:
    """Settle RUNNING trials whose worker is gone: a process of this machine that
    no longer runs (at once), or any worker ``silent`` for GRACE_S."""
    now = time.time()
    with phase.lock():
        dead = []
        for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            if worker_here(trial) is False:
                dead.append((trial, f"worker {trial.user_attrs.get('worker', '?')} is gone"))
            elif silent(trial, now):
                dead.append((trial, "no heartbeat"))
        for trial, why in dead:
            settle(study, trial, f"{why} (found when the sweep was run again)", kind="died")
    return len(dead)


def alive(pid: int) -> bool:
    """Whether process ``pid`` of this machine still runs. A zombie does not:
    a killed worker whose parent died too stays one for as long as nobody
    reaps it (in a container whose first process is no init, for good)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: alive
        return True
    fields = _stat(pid)
    return fields is None or fields[0] not in ENDED  # no /proc here: trust kill()


# Attempts a trial gets. An exception is the trial's own doing: one retry.
# A dead worker (SIGKILL, a lost machine, the OOM killer) is far more often
# the machine's fault, and every trial of its population dies with it, so
# a death counts for little: the cap only stops a trial that kills every
# worker it runs in. Retries run alone, so each such attempt is short.
# SWEEPER_MAX_DEATHS sets the cap (``sweeper.settings``); the tests lower it.
MAX_ATTEMPTS = {"failed": 2, "died": settings.MAX_DEATHS}


def settle(
    study: optuna.Study,
    trial: FrozenTrial | optuna.Trial,
    reason: str,
    *,
    kind: str = "failed",
) -> bool:
    """Mark a trial that did not finish FAIL and queue what should run again.

    ``kind`` is "failed" (an exception), "died" (its worker died) or
    "interrupted" (Ctrl-C, a full disk: queued again as it was, no attempt
    spent). Call under the sweep lock. Returns whether something was queued.
    """
    live = trial if isinstance(trial, optuna.Trial) else optuna.Trial(study, trial._trial_id)
    attrs = dict(trial.user_attrs)
    try:
        live.set_user_attr("error", reason[-2000:])
    except UpdateFinishedTrialError:
        return False  # settled already, by a worker that took this trial's worker for dead
    if _has_twin(study, trial.number, attrs):
        # An earlier settle queued its copy and died before failing it: the
        # copy is the trial now. (Queueing first, failing second, means a crash
        # in between can only leave a twin, never lose the trial.)
        return _fail(study, live, trial, requeued=False)
    if not attrs.get("claimed"):
        # Died while being claimed (a few ms): it never ran. A queued trial goes
        # back as it was; a fresh one just frees its slot.
        fixed = trial.system_attrs.get("fixed_params")
        if fixed is not None:
            study.enqueue_trial(fixed, user_attrs={k: attrs[k] for k in CARRIED if k in attrs})
        return _fail(study, live, trial, requeued=fixed is not None)
    carried = {k: attrs[k] for k in CARRIED if k in attrs}
    if kind != "interrupted":
        attempt = attrs.get("attempt", 1)
        if attempt >= MAX_ATTEMPTS[kind]:
            return _fail(study, live, trial, requeued=False, counted=True)
        carried.update(retry_of=trial.number, attempt=attempt + 1)
    study.enqueue_trial(trial.params, user_attrs=carried)
    return _fail(study, live, trial, requeued=True)


def identity(attrs: dict) -> tuple | None:
    """What makes a trial the same trial again: its slot, or a re-run's (rank, run)."""
    if "slot" in attrs:
        return ("slot", attrs["slot"])
    if "rank" in attrs:
        return ("rerun", attrs["rank"], attrs["run"])
    return None


def _has_twin(study: optuna.Study, number: int, attrs: dict) -> bool:
    key = identity(attrs)
    return key is not None and any(
        t.number != number and counts_towards_plan(t) and identity(t.user_attrs) == key
        for t in study.get_trials(deepcopy=False)
    )


def _fail(study, live, trial, *, requeued: bool, counted: bool = False) -> bool:
    if not counted:
        live.set_user_attr("counted", False)
    study.tell(trial.number, state=TrialState.FAIL)
    return requeued


def quota_left(quota: int | None, done: int) -> int | None:
    """What is left of a worker's quota; None once it is used up (or without one)."""
    if quota is None or done >= quota:
        return None
    return quota - done


def even_quota(remaining: int, workers: int) -> int:
    return math.ceil(remaining / max(1, workers))
