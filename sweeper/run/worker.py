"""A worker: claim trials, train them, tell the study; until the sweep is done.

Local workers (processes the driver starts) and workers on other machines
(``sweeper worker SWEEP --storage URL``) run this same ``work_sweep`` against
the same studies: the search, then the leaderboard re-runs, which the first
worker to find the search complete queues, once, under the sweep's lock.

While it trains, a worker stamps its trials with a heartbeat from a thread,
so that any other worker can tell when it died. SIGTERM (the driver's
answer to Ctrl-C) stops it at the next episode's end: its unfinished trials
are queued again, untouched, and it exits with ``EXIT_INTERRUPTED``. Past its
job's ``deadline`` (``--time-limit``) it claims no new trial: the trials it holds
train to their end, and then it exits with ``EXIT_TIME_LIMIT`` if the sweep still
has work (else 0, as at the end). A full
disk or a results folder it cannot write stops it the same way, with
``EXIT_DISK``: no trial is spent on an error that is not the trial's.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
import traceback
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import optuna
from optuna.exceptions import UpdateFinishedTrialError
from optuna.trial import TrialState

from agents import get_agent
from agents.base import Episode, use_one_core
from agents.validation import clip
from sweeper.results import journal
from sweeper.results.artifacts import is_disk_error
from sweeper.results.layout import tensorboard_dir, trial_dir
from sweeper.results.leaderboard import queue_leaderboard_round
from sweeper.results.standing import counts_towards_plan, standing
from sweeper.results.study import RERUNS, SEARCH
from sweeper.results.tensorboard import TrialBoard
from sweeper.run.claims import (
    HEARTBEAT_S,
    Claim,
    claim_batch,
    even_quota,
    quota_left,
    settle,
    worker_id,
)
from sweeper.run.phases import Phase
from sweeper.run.progress import LiveStatus
from sweeper.run.trial import (
    TrialFailed,
    TrialOutcome,
    TrialPool,
    TrialSpec,
    failure_reason,
)
from sweeper.space import Space

# Trials one worker trains side by side (agents that support populations).
# 32 is where throughput stops growing (docs/PERFORMANCE.md: the K=128 mix is
# no faster); TPE, CMA-ES and GP learn from finished trials, so they get smaller
# populations (NSGA-II draws a generation at a time).
# A PBT search trial is a whole population, claimed one at a time whatever this
# says (``WorkerJob.capacity``); its leaderboard's replays train side by side.
DEFAULT_SIDE_BY_SIDE = {"random": 32, "grid": 32, "qmc": 32, "tpe": 16, "cmaes": 16, "gp": 16,
                        "nsga2": 32, "pbt": 32}  # fmt: skip
# Memory one worker's population may take (its agents' own account: replay rings,
# networks, batches); a batch stops growing there.
DEFAULT_WORKER_MEMORY = 4 * 2**30
POLL_S = 5.0  # how often a worker with nothing to claim looks again
# Why a trial a worker holds can be finished already: a worker of another machine
# found its heartbeat silent past GRACE_S (this machine slept, or lost the
# network) and settled it; its retry stands, so the worker drops it and goes on.
TAKEN_OVER = "settled meanwhile by another worker, which took this one for dead"
EXIT_INTERRUPTED, EXIT_DISK, EXIT_TIME_LIMIT = 3, 4, 5
# The exit code of a command (`sweeper run`, `sweeper worker`) stopped at its time
# limit with work left: sysexits' EX_TEMPFAIL, "try again later" (the same
# command resumes); 130 is Ctrl-C's.
STOPPED_AT_TIME_LIMIT = 75


class Interrupted(BaseException):
    """Raised at an agent's next episode end once the worker was asked to stop."""


class TimeLimitReached(Exception):
    """The job's deadline passed, the worker holds nothing, and its phase has work left."""


@dataclass(frozen=True)
class WorkerJob:
    """What one worker does: the sweep's phases, up to ``side_by_side`` trials at once.

    ``quota`` is this worker's even share of the search, and ``rerun_workers``
    how many share each round of leaderboard re-runs evenly (the driver splits
    the work among its workers), so that with equal budgets all end at about
    the same time; once a share is used up, the worker still takes whatever is
    left whenever its population is empty (``work_phase``). None (a worker
    joining on its own): no share.
    """

    search: Phase
    reruns: Phase
    side_by_side: int = 1
    quota: int | None = None
    rerun_workers: int | None = None
    memory_limit: int = DEFAULT_WORKER_MEMORY
    log_file: str | None = None  # where its output goes; None: the driver's stdout
    driver: int | None = None  # pid of the driver that started it; None: on its own
    deadline: float | None = None  # time.time() after which it claims nothing new

    @property
    def past_deadline(self) -> bool:
        return self.deadline is not None and time.time() >= self.deadline

    def capacity(self, phase: Phase) -> int:
        """The most trials it holds in ``phase``: a PBT search's trial is a whole
        population (its own engine), taken one at a time; a search trial of k
        seeds is k runs, so it holds ``side_by_side // k`` of them (at least one)
        and trains about as many runs at once as with one seed a trial."""
        if phase.population_based:
            return 1
        return max(1, self.side_by_side // phase.seeds_per_trial)


def worker_job(
    space: Space, folder: Path, storage_url: str | None, side_by_side: int | None = None
) -> WorkerJob:
    """What a worker of this sweep does, for ``sweeper run``'s workers and
    ``sweeper worker``'s alike: both phases, up to ``side_by_side`` trials at once
    (default: by sampler, ``DEFAULT_SIDE_BY_SIDE``). Agents that train one run at a
    time claim one at a time: a worker holding 32 tabular trials would train them
    one after another while no other worker could take any; so does a PBT
    sweep's search (``WorkerJob.capacity``). The driver adds its workers' quotas
    and log file (``dataclasses.replace``)."""
    side_by_side = side_by_side or DEFAULT_SIDE_BY_SIDE[space.sampler]
    if not all(get_agent(agent).learner for agent in space.agents):
        side_by_side = 1
    return WorkerJob(Phase(SEARCH, space, folder, storage_url),
                     Phase(RERUNS, space, folder, storage_url),
                     side_by_side=side_by_side)  # fmt: skip


class StopFlag:
    """Whether this worker must stop: SIGTERM came, or the driver that started it is
    gone. Agents see it through their reporters, at their next episode end.

    A driver killed outright (SIGKILL, the OOM killer) cannot tell its workers;
    they would train on as orphans, holding trials nobody waits for. A worker
    started by a driver is its child, so once ``getppid()`` is no longer the
    driver's pid (the kernel re-parented it), it stops as on Ctrl-C and its
    trials are queued again for the next run."""

    def __init__(self) -> None:
        self.set = False
        self.why = "interrupted (SIGTERM: Ctrl-C, or the sweep stopping)"
        self.driver: int | None = None

    def install(self, driver: int | None = None) -> None:
        self.driver = driver
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the driver's to handle
        signal.signal(signal.SIGTERM, lambda *_: setattr(self, "set", True))

    @property
    def requested(self) -> bool:
        if not self.set and self.driver is not None and os.getppid() != self.driver:
            self.set, self.why = True, f"interrupted (its driver is gone: pid {self.driver})"
        return self.set


STOP = StopFlag()


class OptunaReporter:
    """The agent-facing reporter of one trial: progress to the live panel, every
    episode to its TensorBoard run, greedy evaluations at its checkpoints to the
    study, whose pruner may stop it there."""

    def __init__(self, trial: optuna.Trial, live: LiveStatus, board: TrialBoard,
                 heartbeat: Heartbeat) -> None:  # fmt: skip
        self.trial, self.live, self.board, self.heartbeat = trial, live, board, heartbeat

    def report(self, value: float, episodes: int, steps: int) -> None:
        self.live.update(self.trial.number, value, episodes, steps)

    def episode(self, episode: Episode) -> None:
        self.board.episode(episode)

    def should_stop(self) -> bool:
        if STOP.requested:
            raise Interrupted
        return self.trial._trial_id in self.heartbeat.taken  # ends as pruned, then dropped

    def checkpoint(self, steps: int, score: float) -> bool:
        """A greedy evaluation at ``steps`` env steps: the intermediate value the
        pruner compares trials on, at equal compute. A trial another worker has
        settled meanwhile stops here (``TAKEN_OVER``)."""
        try:
            self.trial.report(score, steps)
        except UpdateFinishedTrialError:
            return True
        return self.trial.should_prune()


class Heartbeat:
    """A daemon thread that stamps the trials this worker holds every HEARTBEAT_S,
    and finds those another worker has settled meanwhile (``taken``, by trial id:
    ``TAKEN_OVER``), which their reporters then stop."""

    def __init__(self, interval: float = HEARTBEAT_S) -> None:
        self.interval = interval
        self.trials: dict[int, optuna.Trial] = {}
        self.taken: set[int] = set()
        self.guard = threading.Lock()
        self.quit = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True, name="heartbeat")
        self.thread.start()

    def hold(self, trials: list[optuna.Trial]) -> None:
        with self.guard:
            self.trials.update({t._trial_id: t for t in trials})

    def release(self, trial: optuna.Trial) -> None:
        with self.guard:
            self.trials.pop(trial._trial_id, None)

    def run(self) -> None:
        while not self.quit.wait(self.interval):
            with self.guard:
                held = list(self.trials.values())
            for trial in held:
                try:
                    trial.set_user_attr("heartbeat", time.time())
                except UpdateFinishedTrialError:  # finished: told, or settled elsewhere
                    self.taken.add(trial._trial_id)
                    self.release(trial)
                except Exception:  # the storage, for now: the next round stamps it again
                    pass

    def stop(self) -> None:
        self.quit.set()


def work_sweep(job: WorkerJob) -> int:
    """The whole of a worker's life: search, then re-runs. Returns its exit code."""
    use_one_core()
    STOP.install(job.driver)
    heartbeat = Heartbeat()
    live = LiveStatus(job.search.sweep_dir, worker_id())
    try:
        work_phase(job.search, job, heartbeat, live, job.quota)
        if job.search.space.leaderboard_top:
            # round after round (a race, a confirmation), until none is due
            while waiting := queue_leaderboard(job.search, job.reruns):
                sharers = job.rerun_workers
                quota = None if sharers is None else even_quota(waiting, sharers)
                work_phase(job.reruns, job, heartbeat, live, quota)
    except Interrupted:
        return EXIT_INTERRUPTED
    except TimeLimitReached:
        return EXIT_TIME_LIMIT
    except OSError as error:  # a full disk, met in training (its trials queued again
        if not is_disk_error(error):  # by ``Running.stopped_by_disk``) or between phases
            raise
        print(f"[{job.search.space.name}] stopped: cannot write results ({error})", flush=True)
        return EXIT_DISK
    finally:
        heartbeat.stop()
        live.close()
    return 0


def work_phase(phase: Phase, job: WorkerJob, heartbeat: Heartbeat, live: LiveStatus,
               quota: int | None) -> int:  # fmt: skip
    """Run trials of ``phase`` until none are left to claim; returns how many ran here.

    Continuous batching: the worker keeps its population full. Whenever trials
    leave it (finished, pruned, diverged), it claims more under the lock and
    admits them into the running population, which goes on training, until the
    phase's plan is used up. It holds at most ``job.side_by_side`` trials and no
    more memory than ``job.memory_limit``. It claims no more than what is left
    of ``quota`` (its even share), and once that is used up, more only when its
    population is empty, so that workers starting together split the work
    evenly: the first to find trials free near the end does not take a whole
    population of them while another goes idle. Past the job's deadline it claims
    nothing: once what it holds has finished, it stops (``TimeLimitReached``)
    unless the phase is done.
    """
    study = phase.open_study()
    most = job.capacity(phase)
    capacity = most if quota is None else max(1, min(most, quota))
    running = Running(study, phase, heartbeat, live)
    claimed = 0
    look_again = 0.0  # when to claim again after a claim that found nothing
    # A full disk can meet the worker anywhere in this loop (a claim's or a tell's
    # journal append, not only a trial's files): wherever it does, it stops the
    # worker with what it holds queued again as it was.
    with running.stopped_by_disk():
        while True:
            if STOP.requested:
                running.settle_all(STOP.why, kind="interrupted")
                raise Interrupted
            share = quota_left(quota, claimed)
            # Past its share, a worker takes more only once its population is empty:
            # while it trains, what is free belongs to the shares of the others.
            past_share = quota is not None and share is None and len(running) > 0
            closed = running.holds_retry or past_share or job.past_deadline
            room = 0 if closed else capacity - len(running)
            if room > 0 and (running.left or time.monotonic() >= look_again):
                running.left = False
                memory_left = job.memory_limit - running.memory
                claims = []
                if memory_left > 0 or not len(running):
                    claims = claim_batch(study, phase, room, share, memory_left,
                                         holding_nothing=not len(running))  # fmt: skip
                if claims:
                    running.admit(claims)
                    claimed += len(claims)
                else:
                    look_again = time.monotonic() + POLL_S
            if len(running):
                running.step()
                continue
            if job.past_deadline:
                if remaining_work(phase) or unfinished(study, phase):
                    raise TimeLimitReached
                return claimed
            if not unfinished(study, phase):
                return claimed
            time.sleep(max(0.0, min(POLL_S, look_again - time.monotonic())))


def remaining_work(phase: Phase) -> int:
    """The trials of the phase still to train: queued ones, and planned slots not taken."""
    trials = phase.open_study().get_trials(deepcopy=False)
    queued = sum(1 for t in trials if t.state == TrialState.WAITING)
    taken = sum(1 for t in trials if counts_towards_plan(t))
    return queued + max(0, phase.planned_new - taken)


def unfinished(study: optuna.Study, phase: Phase) -> bool:
    """Whether any trial of the phase is still running or queued."""
    return any(
        t.state in (TrialState.RUNNING, TrialState.WAITING)
        for t in study.get_trials(deepcopy=False)
    )


def queue_leaderboard(search: Phase, reruns: Phase) -> int:
    """Queue the leaderboard's next round, now that the search (or the round before)
    is complete (once: whoever gets here first), and return how many re-runs wait
    to be claimed or still run: 0 once the leaderboard has nothing left to do."""
    search_study, rerun_study = search.open_study(), reruns.open_study()
    with search.lock():
        queue_leaderboard_round(rerun_study, search_study, search.space)
    return sum(1 for t in rerun_study.get_trials(deepcopy=False)
               if t.state in (TrialState.WAITING, TrialState.RUNNING))  # fmt: skip


@dataclass
class HeldTrial:
    """One trial a worker holds, with what it takes: its memory (``Phase.memory``,
    counted once when claimed) and, once training began, its TensorBoard run."""

    trial: optuna.Trial
    spec: TrialSpec
    memory: int
    board: TrialBoard | None = None


class Running:
    """The trials a worker holds: claimed, training in its ``TrialPool``, not yet told.

    Each is told to the study the moment it finishes, and ``left`` is set so that
    the worker claims again. A trial whose own work failed (``TrialFailed``: its
    agent, its env, its result) fails with its retry while the others train on.
    If training raises otherwise, every trial held is settled: queued again as
    it was (Ctrl-C, a full disk) or failed with its retry. Any other
    ``BaseException`` (``SystemExit``, ``KeyboardInterrupt``, a plugin's own) can
    only come from an agent or env here (a worker ignores SIGINT, its own exit
    is outside, and its stop is ``Interrupted``): it fails the trials, not the
    worker.
    """

    def __init__(self, study: optuna.Study, phase: Phase, heartbeat: Heartbeat,
                 live: LiveStatus) -> None:  # fmt: skip
        self.study, self.phase, self.heartbeat, self.live = study, phase, heartbeat, live
        self.pool = TrialPool(self.done)
        self.held: dict[int, HeldTrial] = {}  # by trial number
        self.left = False
        self.holds_retry = False  # a retry trains alone: nothing is claimed beside it

    def __len__(self) -> int:
        return len(self.held)

    @property
    def memory(self) -> int:
        """The memory the trials held allocate (``Phase.memory``)."""
        return sum(held.memory for held in self.held.values())

    def admit(self, claims: list[Claim]) -> None:
        self.heartbeat.hold([trial for trial, _ in claims])
        for trial, spec in claims:
            self.held[trial.number] = HeldTrial(trial, spec, self.phase.memory(spec))
            self.holds_retry = self.holds_retry or "retry_of" in trial.user_attrs
            self.live.track(self.phase.kind, trial.number, spec.meta["label"], spec.budget)
        self.live.write(force=True)
        self.guarded(lambda: self._admit(claims))

    def _admit(self, claims: list[Claim]) -> None:
        for trial, spec in claims:
            out_dir = trial_dir(self.phase.sweep_dir, self.phase.kind, trial.number)
            board = TrialBoard(tensorboard_dir(self.phase.sweep_dir, self.phase.kind,
                                               trial.number))  # fmt: skip
            self.held[trial.number].board = board
            self.pool.admit(spec, out_dir, OptunaReporter(trial, self.live, board, self.heartbeat),
                            tag=trial.number)  # fmt: skip

    def step(self) -> None:
        self.guarded(self.pool.step)

    def done(self, number: int, outcome: TrialOutcome) -> None:
        # held until told: if telling raises, the trial is settled with the others
        held = self.held[number]
        try:
            self._tell(held.trial, outcome)
        except UpdateFinishedTrialError:
            self.release(self.held.pop(number))
            print(f"[{self.phase.study_name}] {held.spec.meta['label']} (#{number}): "
                  f"{TAKEN_OVER}; its result here is dropped", flush=True)  # fmt: skip
            return
        self.release(self.held.pop(number), outcome.objective, outcome.steps)
        print(progress_line(self.study, self.phase, number, held.spec, outcome), flush=True)

    def _tell(self, trial: optuna.Trial, outcome: TrialOutcome) -> None:
        for key, value in outcome.study_attrs().items():
            trial.set_user_attr(key, value)
        with self.phase.lock():  # where a worker elsewhere would settle it: not in between
            if self.study._storage.get_trial(trial._trial_id).state.is_finished():
                raise UpdateFinishedTrialError(f"trial {trial.number} was settled meanwhile")
            if outcome.pruned:
                self.study.tell(trial, state=TrialState.PRUNED)
            else:
                self.study.tell(trial, outcome.objective)

    def release(self, held: HeldTrial, objective: float | None = None, steps: int = 0) -> None:
        """What a trial no longer held leaves behind: its TensorBoard run closed (with
        its objective, once it has one), its heartbeat and live line stopped."""
        if held.board is not None:
            held.board.close(objective, steps)
        self.heartbeat.release(held.trial)
        self.live.drop(held.trial.number)
        self.left = True
        if not self.held:
            self.holds_retry = False

    def guarded(self, work) -> None:
        """Run ``work``; if it raises, settle every trial held (see the class docstring)."""
        try:
            work()
        except Interrupted:
            self.settle_all(STOP.why, kind="interrupted")
            raise
        except TrialFailed as failed:
            for number, error in failed.failures:
                self.fail([self.held.pop(number)], error)
        except Exception as error:
            if is_disk_error(error):
                raise  # no trial's fault: ``stopped_by_disk``
            self.fail(self._drop_all(), error)
        except BaseException as error:  # sys.exit, KeyboardInterrupt...: an agent's or env's
            self.fail(self._drop_all(), error)

    @contextlib.contextmanager
    def stopped_by_disk(self) -> Iterator[None]:
        """A full or unwritable results disk met inside, wherever (a trial's files, a
        claim's or a tell's journal append): every trial held is queued again as it
        was, no attempt spent, and the error goes on to stop the worker (``work_sweep``)."""
        try:
            yield
        except OSError as error:
            if not is_disk_error(error):
                raise
            journal.release_reserve(self.phase.sweep_dir)  # room for the journal's records
            self.settle_all(f"not written: {error}", kind="interrupted")
            raise

    def settle_all(self, reason: str, *, kind: str) -> None:
        held = self._drop_all()
        try:
            with self.phase.lock():
                for each in held:
                    settle(self.study, each.trial, reason, kind=kind)
        except OSError:
            # The storage cannot be written either (a full disk): the trials stay
            # RUNNING and the next run recovers them.
            pass
        for each in held:
            self.release(each)

    def fail(self, held: list[HeldTrial], error: BaseException) -> None:
        """Fail these trials (no longer held) for ``error``, each with its retry."""
        reason = failure_reason(error)
        details = "".join(traceback.format_exception(error))
        with self.phase.lock():
            for each in held:
                retried = settle(self.study, each.trial, details)
                print(f"[{self.phase.study_name}] {each.spec.meta['label']} "
                      f"(#{each.trial.number}) failed: {clip(reason, 400)}"
                      + ("; queued for one retry" if retried else ""), flush=True)  # fmt: skip
        for each in held:
            self.release(each)

    def _drop_all(self) -> list[HeldTrial]:
        """Every trial held, handed over; the pool that trained them is dropped."""
        held, self.held = list(self.held.values()), {}
        self.pool = TrialPool(self.done)
        return held


def progress_line(
    study: optuna.Study, phase: Phase, number: int, spec: TrialSpec, outcome: TrialOutcome
) -> str:
    """One line per finished trial: progress, this trial's score, the best so far."""
    now = standing(phase.kind, phase.planned_new, study.get_trials(deepcopy=False), [])
    if outcome.stop_reason == "pruned" and outcome.checkpoints:
        steps, score = outcome.checkpoints[-1]
        result = f"pruned at {int(steps):,} steps (greedy {score:.2f})"
    elif outcome.pruned:
        result = f"pruned ({outcome.stop_reason})"
    else:
        result = f"{outcome.objective:.2f}"
    line = (
        f"[{phase.study_name}] {now.finished}/{now.planned} | {spec.meta['label']} (#{number}): "
        f"{result} | {outcome.steps} steps, {outcome.episodes} episodes"
        f"{f' over {len(outcome.seeds)} seeds' if outcome.seeds else ''}, "
        f"{outcome.wall_time_s:.0f} s"
    )
    if phase.kind == SEARCH and now.best is not None:
        line += f" | best {now.best.value:.2f} ({now.best.user_attrs.get('label')})"
    return line
