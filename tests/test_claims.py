"""Claiming trials: fair shares, retries on their own, exact totals, memory bound."""

from __future__ import annotations

from optuna.trial import TrialState

from agents import make_config
from sweeper.results.folder import prepare_sweep
from sweeper.results.standing import counts_towards_plan
from sweeper.results.study import RERUNS, SEARCH
from sweeper.run.claims import MAX_ATTEMPTS, claim_batch, quota_left, settle
from sweeper.run.driver import create_studies, stopped_message
from sweeper.run.phases import Phase
from sweeper.space import load_space

SPACE = """\
agent: dqn
trials: 10
seed: 3
budget: {max_steps: 100}
fixed: {buffer_size: 1000}
params:
  lr: [0.001, 0.0001]
"""


def make_phase(write_space, results) -> Phase:
    space = load_space(str(write_space(SPACE, name="claims")))
    folder, _ = prepare_sweep(space, results, None)
    phase = Phase(SEARCH, space, folder)
    create_studies([phase])
    return phase


def finish(study, claims) -> None:
    for trial, _ in claims:
        study.tell(trial, 0.0)


def test_quotas_split_the_work_and_the_total_is_exact(write_space, results):
    phase = make_phase(write_space, results)
    study = phase.open_study()
    # Two workers with quota 5 each and populations of 3: 3 + 3, then 2 + 2.
    a1 = claim_batch(study, phase, size=3, quota=quota_left(5, 0))
    b1 = claim_batch(study, phase, size=3, quota=quota_left(5, 0))
    finish(study, a1 + b1)
    a2 = claim_batch(study, phase, size=3, quota=quota_left(5, len(a1)))
    b2 = claim_batch(study, phase, size=3, quota=quota_left(5, len(b1)))
    assert [len(c) for c in (a1, b1, a2, b2)] == [3, 3, 2, 2]
    assert quota_left(5, 5) is None  # used up: a worker then takes what is left
    first, second = a1 + a2, b1 + b2
    finish(study, a2 + b2)
    assert claim_batch(study, phase, size=32) == []
    slots = sorted(t.user_attrs["slot"] for t in study.get_trials())
    assert slots == list(range(10))
    assert {spec.seed for _, spec in first + second} == {
        t.user_attrs["seed"] for t in study.get_trials()
    }


def test_a_failed_trial_is_retried_alone_with_its_params_seed_and_slot(write_space, results):
    phase = make_phase(write_space, results)
    study = phase.open_study()
    claims = claim_batch(study, phase, size=4)
    failed, _ = claims[1]
    assert settle(study, failed, "boom")
    finish(study, [claims[0], claims[2], claims[3]])
    retry = claim_batch(study, phase, size=4)
    assert len(retry) == 1
    trial, spec = retry[0]
    assert trial.params == failed.params
    assert trial.user_attrs["retry_of"] == failed.number
    for key in ("seed", "slot", "label"):
        assert trial.user_attrs[key] == failed.user_attrs[key]
    assert spec.seed == failed.user_attrs["seed"]
    # A retry that fails again stays failed and keeps its slot: no third attempt.
    assert not settle(study, trial, "boom again")
    rest = claim_batch(study, phase, size=32)
    assert len(rest) == 6  # slots 4..9
    finish(study, rest)
    trials = study.get_trials()
    assert sum(counts_towards_plan(t) for t in trials) == 10
    assert sum(t.state == TrialState.COMPLETE for t in trials) == 9
    assert claim_batch(study, phase, size=32) == []


def test_a_batch_stops_at_its_memory_limit(write_space, results):
    phase = make_phase(write_space, results)
    study = phase.open_study()
    spec = claim_batch(study, phase, size=1)[0][1]
    one_trial = phase.memory(spec)
    parts = make_config("dqn", spec.values).memory_parts(8, 4)
    assert one_trial == sum(parts.values())  # the agent's own account of its memory
    assert parts["replay buffer"] == 1000 * (8 * 8 + 12)  # (obs, next_obs, a, r, done) float32
    assert len(claim_batch(study, phase, size=8, memory_limit=3 * one_trial)) == 3
    assert len(claim_batch(study, phase, size=8, memory_limit=1)) == 1  # at least one


def test_the_memory_of_a_trial_counts_its_agent_defaults(write_space, results):
    """A space that leaves buffer_size unset still holds DQN's default 100,000."""
    space = load_space(str(write_space(SPACE.replace("fixed: {buffer_size: 1000}\n", ""),
                                       name="defaults")))  # fmt: skip
    folder, _ = prepare_sweep(space, results, None)
    phase = Phase(SEARCH, space, folder)
    create_studies([phase])
    spec = claim_batch(phase.open_study(), phase, size=1)[0][1]
    assert "buffer_size" not in spec.values
    assert phase.memory(spec) > 100_000 * (8 * 8 + 12)


def test_attempts_depend_on_how_a_trial_ended(write_space, results):
    phase = make_phase(write_space, results)
    study = phase.open_study()

    def attempts_until_given_up(kind: str) -> int:
        (claim,) = claim_batch(study, phase, size=1)
        trial, attempts = claim[0], 1
        while settle(study, trial, kind, kind=kind):
            (claim,) = claim_batch(study, phase, size=1)
            assert claim[0].user_attrs["slot"] == trial.user_attrs["slot"]
            trial, attempts = claim[0], attempts + 1
            assert attempts < 50, "never gives up"
        return attempts

    assert attempts_until_given_up("failed") == MAX_ATTEMPTS["failed"] == 2
    assert attempts_until_given_up("died") == MAX_ATTEMPTS["died"] == 10
    # An interrupted trial never spends an attempt: it comes back as it was.
    (claim,) = claim_batch(study, phase, size=1)
    for _ in range(MAX_ATTEMPTS["died"] + 1):
        assert settle(study, claim[0], "Ctrl-C", kind="interrupted")
        (claim,) = claim_batch(study, phase, size=1)
    assert "attempt" not in claim[0].user_attrs


def test_the_stop_message_counts_the_re_runs_once_they_are_queued(write_space, results):
    search = make_phase(write_space, results)
    reruns = Phase(RERUNS, search.space, search.sweep_dir)
    create_studies([reruns])
    study = search.open_study()
    finish(study, claim_batch(study, search, size=10))
    assert stopped_message(search, reruns, "interrupted") == (
        "interrupted: 10/10 search trials finished, 0 queued to run again. "
        "Run the same command again to resume."
    )
    rerun_study = reruns.open_study()
    for run in (1, 2, 3):
        rerun_study.enqueue_trial({"lr": 0.001}, user_attrs={"run": run})
    rerun_study.tell(rerun_study.ask(), 0.0)
    assert stopped_message(search, reruns, "interrupted").startswith(
        "interrupted: 10/10 search trials and 1/3 re-runs finished, 2 queued to run again."
    )
