"""Search spaces: the shipped ones plan as documented, bad ones fail with one clear line."""

from __future__ import annotations

import itertools
import subprocess
from pathlib import Path

import optuna
import pytest

from sweeper import api
from sweeper.cli import main
from sweeper.results.study import SEARCH
from sweeper.run.phases import Phase, quiet_sampler
from sweeper.space import SpaceError, available_spaces, load_space, parse_space
from tests.conftest import SWEEPER, run_env

BAD_SPACES = sorted((Path(__file__).parent / "bad_spaces").glob("*.yaml"))


def expected_message(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: "), f"{path} must start with '# expect: <message>'"
    return first.removeprefix("# expect: ")


@pytest.mark.parametrize(
    ("space", "trials"),
    [
        ("random_dqn", 400),
        ("grid_dqn", 16),
        ("grid_dqn_wind", 16),
        ("grid_ddqn", 16),
        ("grid_ddqn_wind", 16),
        ("grid_epsilon", 192),
        ("grid_epsilon_gamma99", 240),
        ("tpe_dqn", 100),
        ("pbt_dqn", 2),
        ("smoke", 4),
        ("smoke_race", 4),
        ("pool_dqn", 8),
    ],
)
def test_shipped_spaces_plan_their_documented_trial_counts(space, trials, capsys):
    assert main(["plan", space]) == 0
    out = capsys.readouterr().out
    assert f"\ntrials: {trials}\n" in out


def test_every_shipped_space_loads():
    assert {"random_dqn", "grid_dqn", "grid_epsilon", "tpe_dqn", "smoke"} <= set(available_spaces())
    for name in available_spaces():
        load_space(name)


def test_random_dqn_is_seed_001s_search():
    space = load_space("random_dqn")
    assert space.grid() == {
        "lr": [0.005, 0.001, 0.0005, 0.0001],
        "gamma": [0.99, 0.95, 0.85, 0.80],
        "batch_size": [32, 64, 128],
        "hidden_size": [32, 64, 128],
    }
    assert (space.leaderboard_top, space.leaderboard_seeds) == (15, 5)
    assert space.label(0) == "exp 1 trial 1"
    assert space.label(249) == "exp 13 trial 10"  # the paper's best single run
    assert space.label(399) == "exp 20 trial 20"


def test_extended_spaces_inherit_and_override():
    wind, ddqn = load_space("grid_ddqn_wind"), load_space("grid_ddqn")
    assert wind.env.kwargs == {"enable_wind": True} and ddqn.env.kwargs == {"enable_wind": False}
    assert wind.agent == ddqn.agent == "ddqn"
    assert wind.fixed["tau"] == 0.001 and load_space("grid_dqn").fixed["tau"] == 1.0
    assert wind.name == "grid_ddqn_wind"
    assert load_space("grid_epsilon_gamma99").grid()["gamma"] == [1.0, 0.5, 0.3, 0.1, 0.99]


@pytest.mark.parametrize("name", ["grid_dqn", "grid_epsilon"])
def test_grid_enumerates_exactly_its_product(name, tmp_path):
    space = load_space(name)
    phase = Phase(SEARCH, space, tmp_path)
    study = optuna.create_study(direction="maximize")
    seen = []
    for number in range(space.trials):
        study.sampler = phase.sampler(number)
        trial = study.ask()
        params = space.suggest(trial)
        seen.append(tuple(params[p] for p in space.grid()))
        study.sampler = quiet_sampler()
        study.tell(trial, 0.0)
    assert sorted(seen) == sorted(itertools.product(*space.grid().values()))


def test_points_train_exactly_the_listed_configurations_in_order(write_space, tmp_path):
    path = write_space(
        "agent: dqn\nsampler: grid\nbudget: {max_steps: 100}\nfixed: {batch_size: 32}\n"
        "points:\n  - {lr: 0.001, gamma: 0.99}\n  - {lr: 0.0001, gamma: 0.99}\n"
        "  - {lr: 0.001, gamma: 0.9}\n"
    )
    space = load_space(str(path))
    assert space.trials == 3
    assert space.grid() == {"lr": [0.001, 0.0001], "gamma": [0.99, 0.9]}
    phase = Phase(SEARCH, space, tmp_path)
    study = optuna.create_study(direction="maximize")
    seen = []
    for slot in (2, 0, 1):  # a slot's point does not depend on the order slots are drawn
        study.sampler = phase.sampler(slot)
        seen.append((slot, space.suggest(study.ask())))
    assert sorted(seen) == [(k, dict(p)) for k, p in enumerate(space.points)]
    assert [p for _, p in sorted(seen)] == [
        {"lr": 0.001, "gamma": 0.99},
        {"lr": 0.0001, "gamma": 0.99},
        {"lr": 0.001, "gamma": 0.9},
    ]
    recorded = parse_space(space.to_dict(), source="sweep.json", default_name="space")
    assert "params" not in space.to_dict()
    assert recorded.points == space.points and recorded.trials == 3


def test_random_draws_depend_only_on_trial_number(tmp_path):
    space = load_space("random_dqn")
    phase = Phase(SEARCH, space, tmp_path)

    def draw(numbers):
        study = optuna.create_study(direction="maximize")
        out = {}
        for number in numbers:
            study.sampler = phase.sampler(number)
            out[number] = space.suggest(study.ask())
        return out

    forward, shuffled = draw(range(6)), draw([5, 3, 1, 0, 2, 4])
    assert forward == shuffled
    assert len({tuple(p.items()) for p in forward.values()}) > 1


def test_yaml_numbers_without_a_decimal_point_are_read_as_numbers(write_space):
    # PyYAML reads 1e-4 as a string; the space reader converts it for numeric keys.
    path = write_space("agent: dqn\ntrials: 1\nbudget: {max_steps: 1e3}\nfixed: {lr: 1e-4}\n")
    space = load_space(str(path))
    assert space.fixed["lr"] == 1e-4 and space.budget.max_steps == 1000


@pytest.mark.parametrize("path", BAD_SPACES, ids=lambda p: p.stem)
def test_bad_space_is_one_clear_line_exit_2_and_nothing_written(path, results, capsys):
    expected = expected_message(path)
    with pytest.raises(SpaceError) as error:
        load_space(str(path))
    assert str(error.value).startswith(f"{path}: ")
    assert expected in str(error.value)

    assert main(["run", str(path), "--results", str(results)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err and str(path) in err
    assert list(results.iterdir()) == []


def test_an_unknown_space_name_says_the_closest_and_where_the_list_is(capsys):
    """One short line, whatever the number of shipped spaces (their whole list was
    clipped in the middle once there were 40 of them)."""
    shipped = len(available_spaces())
    assert main(["plan", "random_dqm"]) == 2
    assert capsys.readouterr().err == (
        "sweeper: error: random_dqm: space: unknown search space; did you mean random_dqn or "
        f"random_dqn_100? `sweeper list` lists the {shipped} known ones, or give a YAML "
        "file's path\n")  # fmt: skip
    assert main(["plan", "no_such_space"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sweeper: error: no_such_space: space: unknown search space; `sweeper")


def test_console_script_exit_code_for_a_bad_space():
    path = BAD_SPACES[0]
    done = subprocess.run(
        [SWEEPER, "plan", str(path)], capture_output=True, text=True, env=run_env()
    )
    assert done.returncode == 2
    assert done.stderr.startswith("sweeper: error: ") and expected_message(path) in done.stderr


def test_extends_names_a_file_that_is_not_a_space_and_never_shows_it(write_space, capsys):
    write_space("a private line of notes that is not YAML for a space\n" * 300, name="notes")
    path = write_space("extends: notes\nagent: dqn\n")
    assert main(["plan", str(path)]) == 2
    assert capsys.readouterr().err == (
        f"sweeper: error: {path}: extends: {path.parent / 'notes.yaml'} is not a search space "
        "(expected a mapping of space keys, got a str)\n"
    )


def test_extends_never_shows_the_keys_of_a_mapping_that_is_not_a_space(write_space, capsys):
    write_space("root:$6$saltsalt$HASHxyz:19000:0:99999:7:::\n", name="shadow")  # key: value
    path = write_space("extends: shadow\nagent: dqn\n")
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert err == (f"sweeper: error: {path}: extends: {path.parent / 'shadow.yaml'} is not a "
                   "search space (it has keys no space has)\n")  # fmt: skip


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("fixed: {epsilon_schedule: " + "x" * 10_000 + "}", "fixed.epsilon_schedule"),
        ("fixed: {lr: [" + ", ".join(["[1, 2, 3]"] * 3000) + "]}", "fixed.lr"),
        ("sampler: " + "s" * 10_000, "sampler.name"),
        ("env: " + "E" * 10_000, "env.id"),
    ],
)
def test_error_messages_show_only_a_short_excerpt_of_a_value(text, key, write_space, capsys):
    path = write_space(f"agent: dqn\ntrials: 2\nbudget: {{max_steps: 100}}\n{text}\n")
    assert main(["plan", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"sweeper: error: {path}: {key}: ") and err.count("\n") == 1
    assert len(err) < len(str(path)) + 200 and "..." in err


def test_a_trial_too_large_for_the_machine_names_the_key_and_both_sizes(write_space, monkeypatch):
    monkeypatch.setattr("agents.base.machine_memory", lambda: 4 * 2**30)
    path = write_space(
        "agent: dqn\ntrials: 2\nbudget: {max_steps: 100}\n"
        "params:\n  buffer_size: {low: 1000, high: 100000000}\n"
    )
    with pytest.raises(SpaceError) as error:
        load_space(str(path))
    assert str(error.value) == (
        f"{path}: params.buffer_size: a trial would need 7.1 GiB of memory (replay buffer "
        "7.1 GiB, networks 97.6 KiB, batch 109.8 KiB), this machine has 4.0 GiB"
    )
    monkeypatch.setattr("agents.base.machine_memory", lambda: 16 * 2**30)
    space = load_space(str(path))  # it fits a bigger machine
    # ... and a sweep's recorded space still reads (a report) on the smaller one.
    monkeypatch.setattr("agents.base.machine_memory", lambda: 4 * 2**30)
    recorded = parse_space(space.to_dict(), source="sweep.json", default_name="space")
    assert recorded.params == space.params


def test_pbt_populations_trained_at_once_all_count_against_the_machine(
    write_space, results, monkeypatch, capsys
):
    for where in ("agents.base.machine_memory", "sweeper.space.machine_memory"):
        monkeypatch.setattr(where, lambda: 4 * 2**30)
    monkeypatch.setattr("sweeper.space.DEFAULT_WORKERS", 2, raising=False)  # on any machine
    space = ("agent: dqn\nsampler: pbt\ntrials: {trials}\nbudget: {{max_steps: 10000}}\n"
             "fixed: {{buffer_size: 100000}}\nparams:\n  lr: [0.001, 0.0005]\n"
             "pbt: {{interval: 1000, population: 200}}\n")  # fmt: skip
    path = write_space(space.format(trials=2))
    with pytest.raises(SpaceError) as error:  # 2.9 GiB a population, one per worker
        load_space(str(path))
    assert str(error.value).startswith(
        f"{path}: pbt.population: 2 populations of 200 members trained at once (one a "
        "worker; 2 workers by default) would need up to 5.8 GiB of memory"
    )
    assert load_space(str(path), workers=1).pbt.population == 200  # one at a time fits
    assert main(["run", str(path), "--workers", "3", "--results", str(results)]) == 2
    err = capsys.readouterr().err
    assert "2 populations of 200 members trained at once (one a worker; --workers 3)" in err
    assert err.count("\n") == 1 and list(results.iterdir()) == []
    with pytest.raises(SpaceError, match=r"trained at once \(one a worker; --workers 3\)"):
        api.run(str(path), results, workers=3)  # the API counts its workers too
    assert list(results.iterdir()) == []
    load_space(str(write_space(space.format(trials=1), name="one")))  # one population at once


def test_the_machine_limit_covers_tabular_tables_within_their_own_limit(write_space, monkeypatch):
    # 16 bins a dimension: a 2.0 GiB table, within memory_limit_gib (2.0), not in 1 GiB.
    monkeypatch.setattr("agents.base.machine_memory", lambda: 2**30)
    bins = ", ".join(f"bins_{d}: 16" for d in ("x", "y", "vx", "vy", "angle", "omega"))
    path = write_space(
        f"agent: sarsa_tabular\ntrials: 2\nbudget: {{max_episodes: 2}}\nfixed: {{{bins}}}\n"
    )
    with pytest.raises(SpaceError) as error:
        load_space(str(path))
    assert str(error.value) == (
        f"{path}: fixed: a trial would need 2.0 GiB of memory (Q-table 2.0 GiB), "
        "this machine has 1.0 GiB"
    )


def test_a_comparison_agent_given_nothing_runs_at_its_defaults(write_space):
    space = load_space(str(write_space("agents:\n  random:\n  heuristic_gym:\n")))
    assert space.agents == ("random", "heuristic_gym") and space.arms["random"].fixed == {}


def test_a_quoted_integer_keeps_every_digit(write_space):
    """Read through a float, 10000000000000001 would plan as 10000000000000000."""
    space = load_space(str(write_space(
        "agent: random\ntrials: 1\nbudget: {max_steps: '10000000000000001'}\n"
    )))  # fmt: skip
    assert space.budget.max_steps == 10000000000000001
