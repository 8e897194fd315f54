"""Past one machine: a sweep created first (`sweeper create`), then joined by many
workers at once, on a real PostgreSQL server; by a real Slurm job array of the
shipped template; and the shipped Kubernetes manifests against Kubernetes' schemas."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import optuna
import pytest
import sqlalchemy
import yaml
from optuna.trial import TrialState

from sweeper.results.study import read_storage
from tests.conftest import ROOT, SWEEPER, run_env
from tests.postgres import PASSWORD, server_or_skip
from tests.slurm import SlurmUnavailable, start_cluster

TEMPLATE = ROOT / "deploy" / "slurm" / "sweeper-worker.sbatch"
MANIFESTS = sorted((ROOT / "deploy" / "kubernetes").glob("*.yaml"))

SPACE = """\
agent: dqn
sampler: random
trials: {trials}
seed: 5
budget: {{max_steps: {steps}}}
eval_episodes: 2
fixed: {{buffer_size: 2000, learning_starts: 200, hidden_size: 16}}
params:
  lr: [0.001, 0.0005, 0.0001]
  batch_size: [16, 32]
leaderboard: {{top: 2, seeds: 2}}
"""


@pytest.fixture
def postgres():
    """A server of its own: the database starts empty, without Optuna's tables."""
    yield from server_or_skip()


def without_password(url: str) -> str:
    return url.replace(f":{PASSWORD}@", "@")


def trials(url: str, study: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=study, storage=read_storage(url, Path("."))).get_trials()


def tables(url: str) -> list[str]:
    engine = sqlalchemy.create_engine(url, poolclass=sqlalchemy.pool.NullPool)
    try:
        return sqlalchemy.inspect(engine).get_table_names()
    finally:
        engine.dispose()


def assert_ran_as_planned(url: str, name: str, planned: int) -> None:
    """Exactly the planned trials, each slot once, then each re-run once."""
    search = trials(url, name)
    complete = [t for t in search if t.state == TrialState.COMPLETE]
    assert sorted(t.user_attrs["slot"] for t in complete) == list(range(planned))
    assert not [t for t in search if t.state != TrialState.COMPLETE]
    reruns = [t for t in trials(url, f"{name}:reruns") if t.state == TrialState.COMPLETE]
    assert sorted((t.user_attrs["rank"], t.user_attrs["run"]) for t in reruns) == [
        (1, 1), (1, 2), (2, 1), (2, 2)]  # fmt: skip


def test_a_worker_on_an_empty_database_is_one_line_and_writes_nothing(postgres, tmp_path):
    done = subprocess.run(
        [SWEEPER, "worker", "nothing", "--storage", postgres.url, "--results", str(tmp_path)],
        env=run_env(), capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert done.stderr.count("\n") == 1 and "sweeper create" in done.stderr, done.stderr
    assert PASSWORD not in done.stderr + done.stdout
    assert tables(postgres.url) == []  # a worker never creates Optuna's tables


def test_tables_not_yet_stamped_are_not_opened_and_not_written(postgres):
    """Between creating Optuna's tables and stamping them, `sweeper create` holds a
    database that a reader must leave alone: Optuna's storage would insert the
    version row and the stamp itself, racing their creator for both."""
    from optuna.storages._rdb import models

    from sweeper.results.study import NoSweepsHere, _database

    engine = sqlalchemy.create_engine(postgres.url, poolclass=sqlalchemy.pool.NullPool)
    try:
        models.BaseModel.metadata.create_all(engine)  # the creator's first step only
        with pytest.raises(NoSweepsHere):
            _database(postgres.url)
        with engine.connect() as connection:
            rows = connection.execute(sqlalchemy.text("SELECT count(*) FROM version_info"))
            assert rows.scalar() == 0
        assert "alembic_version" not in tables(postgres.url)
    finally:
        engine.dispose()


def test_eight_workers_started_together_after_create_all_join(postgres, write_space, tmp_path):
    url, name, planned = postgres.url, "together", 16
    path = write_space(SPACE.format(trials=planned, steps=600), name=name)
    results = tmp_path / "results"
    created = subprocess.run([SWEEPER, "create", str(path), "--storage", url, "--results",
                              str(results)], env=run_env(), capture_output=True, text=True,
                             timeout=120)  # fmt: skip
    assert created.returncode == 0, created.stderr
    assert f"{planned} search trials planned (0 finished)" in created.stdout
    assert trials(url, name) == []  # nothing ran
    env = {**run_env(), "SWEEPER_STORAGE": without_password(url), "PGPASSWORD": PASSWORD}
    command = [SWEEPER, "worker", name, "--side-by-side", "2", "--results", str(results)]
    workers = [
        subprocess.Popen(
            command, env=env, text=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        for _ in range(8)
    ]
    outputs = [worker.communicate(timeout=600) for worker in workers]
    for worker, (out, err) in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, err
        assert "error" not in err.lower() and "Traceback" not in err, err
        assert PASSWORD not in out + err
    assert_ran_as_planned(url, name, planned)
    ran_by = {t.user_attrs["worker"] for t in trials(url, name)}
    assert len(ran_by) >= 2, ran_by  # they shared the work


@pytest.fixture
def full_postgres():
    """A server with room for three clients of the sweeper user (6 less 3 reserved)."""
    yield from server_or_skip("-c max_connections=6 -c superuser_reserved_connections=3")


def hold_every_slot(url: str) -> list:
    """Connections of the sweeper user until the server refuses the next one."""
    import psycopg

    held = []
    while True:
        try:
            held.append(psycopg.connect(url))
        except psycopg.OperationalError as error:
            assert "remaining connection slots are reserved" in str(error) or (
                "too many clients" in str(error)
            ), error
            return held
        assert len(held) < 10


def create_sweep(url: str, name: str, write_space, results: Path) -> None:
    path = write_space(SPACE.format(trials=2, steps=600), name=name)
    created = subprocess.run([SWEEPER, "create", str(path), "--storage", url, "--results",
                              str(results)], env=run_env(), capture_output=True, text=True,
                             timeout=120)  # fmt: skip
    assert created.returncode == 0, created.stderr


def test_a_worker_refused_by_a_full_server_waits_for_a_slot(full_postgres, write_space,
                                                            tmp_path):  # fmt: skip
    url, name, results = full_postgres.url, "full", tmp_path / "results"
    create_sweep(url, name, write_space, results)
    held = hold_every_slot(url)
    errors = tmp_path / "worker.err"
    with open(errors, "w") as err:
        worker = subprocess.Popen(
            [SWEEPER, "worker", name, "--storage", url, "--side-by-side", "2", "--results",
             str(results)], env={**run_env(), "SWEEPER_CONNECT_WAIT_S": "300"},
            stdout=subprocess.PIPE, stderr=err, text=True,
        )  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while "no free connection" not in errors.read_text():
            assert worker.poll() is None, errors.read_text()
            assert time.monotonic() < deadline
            time.sleep(0.2)
        time.sleep(2)
        assert worker.poll() is None  # still waiting, not failed
    finally:
        for connection in held:
            connection.close()
    out, _ = worker.communicate(timeout=600)
    assert worker.returncode == 0, errors.read_text()
    assert errors.read_text().count("no free connection") == 1  # said once
    assert PASSWORD not in out + errors.read_text()
    assert_ran_as_planned(url, name, 2)


def test_a_worker_gives_up_on_a_full_server_after_its_wait_with_one_line(
    full_postgres, write_space, tmp_path
):
    url, name, results = full_postgres.url, "full", tmp_path / "results"
    create_sweep(url, name, write_space, results)
    held = hold_every_slot(url)
    try:
        done = subprocess.run(
            [SWEEPER, "worker", name, "--storage", url, "--results", str(results)],
            env={**run_env(), "SWEEPER_CONNECT_WAIT_S": "3"}, capture_output=True, text=True,
            timeout=120,
        )  # fmt: skip
    finally:
        for connection in held:
            connection.close()
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 2 and "no free connection" in lines[0], done.stderr  # warning, error
    assert lines[1].startswith("sweeper: error: --storage") and "connection slots" in lines[1]
    assert PASSWORD not in done.stderr + done.stdout


@pytest.fixture
def slurm():
    try:
        cluster = start_cluster(cpus=8)
    except SlurmUnavailable as error:
        pytest.skip(f"no Slurm for this test: {error}")
    yield cluster
    cluster.stop()


def test_a_slurm_array_of_the_shipped_template_runs_a_sweep_to_its_end(
    postgres, slurm, write_space, tmp_path
):
    url, name, planned, tasks = postgres.url, "array", 8, 4
    path = write_space(SPACE.format(trials=planned, steps=3000), name=name)
    results = tmp_path / "results"
    env = {**run_env(), "SWEEPER_STORAGE": without_password(url), "PGPASSWORD": PASSWORD}
    created = subprocess.run([SWEEPER, "create", str(path), "--results", str(results)],
                             env=env, capture_output=True, text=True, timeout=120)  # fmt: skip
    assert created.returncode == 0, created.stderr
    job_env = {**env, "SWEEP": name, "SWEEPER": SWEEPER, "SWEEPER_RESULTS": str(results),
               "SWEEPER_SIDE_BY_SIDE": "2"}  # fmt: skip
    started = time.monotonic()
    submitted = slurm.sbatch(TEMPLATE, f"--array=0-{tasks - 1}", env=job_env, cwd=tmp_path,
                             timeout=900)  # fmt: skip
    wall = time.monotonic() - started
    outputs = sorted(tmp_path.glob("sweeper-worker-*_*.out"))
    logs = {p.name: p.read_text() for p in outputs}
    assert submitted.returncode == 0, (submitted.stderr, logs, slurm.logs())
    assert len(outputs) == tasks, logs
    for text in logs.values():
        assert "worker joining sweep array" in text and "Traceback" not in text, text
        assert "Leaderboard" in text, text  # each worker printed the finished sweep's report
    assert_ran_as_planned(url, name, planned)
    assert len({t.user_attrs["worker"] for t in trials(url, name)}) >= 2
    everything = [*logs.values(), TEMPLATE.read_text()]
    everything += [p.read_text(errors="replace") for p in results.rglob("*") if p.is_file()
                   and p.suffix in (".json", ".csv", ".txt", ".log")]  # fmt: skip
    assert not any(PASSWORD in text for text in everything)
    report = subprocess.run([SWEEPER, "report", name, "--results", str(results)], env=env,
                            capture_output=True, text=True, timeout=120)  # fmt: skip
    assert report.returncode == 0, report.stderr
    assert f"{planned}/{planned} trials finished" in report.stdout
    print(f"slurm array of {tasks} workers: {planned} trials and 4 re-runs in {wall:.0f} s")


def test_the_kubernetes_manifests_pass_kubernetes_schemas_and_hold_no_secret():
    assert MANIFESTS
    validate = Path(sys.executable).parent / "kubernetes-validate"
    done = subprocess.run([str(validate), "--strict", *map(str, MANIFESTS)],
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    assert done.stdout.count("passed") == 5, done.stdout  # every resource, none skipped
    documents = [d for p in MANIFESTS for d in yaml.safe_load_all(p.read_text()) if d]
    for document in documents:
        for container in _containers(document):
            for variable in container.get("env", []):
                if "PASSWORD" in variable["name"]:  # only ever from the Secret
                    assert "value" not in variable, variable
                    assert variable["valueFrom"]["secretKeyRef"]["name"] == "sweeper-db"
                else:
                    assert "@" not in variable.get("value", "").split("//")[-1].split("@")[0]
    jobs = {d["metadata"]["name"]: d for d in documents if d["kind"] == "Job"}
    assert jobs["sweeper-create"]["spec"]["template"]["spec"]["containers"][0]["args"][0] == (
        "create"
    )
    worker = jobs["sweeper-worker"]["spec"]
    assert worker["parallelism"] > 1
    assert worker["template"]["spec"]["containers"][0]["args"][0] == "worker"


def _containers(document: dict) -> list[dict]:
    spec = document.get("spec", {})
    return spec.get("template", {}).get("spec", {}).get("containers", [])
