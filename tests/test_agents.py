"""The seeds' other methods: every agent through a sweep, their update rules by hand."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from optuna.trial import TrialState

from agents import AGENTS, Budget, ConfigError, EnvSpec, get_agent, make_config
from agents.base import format_bytes, machine_memory
from agents.config import field_types
from agents.dqn import DQNConfig
from agents.evaluation import evaluate
from agents.heuristics import ValueHeuristicConfig, ValueHeuristicPolicy
from agents.linear_sarsa import Features, LinearSarsaConfig, sarsa_update
from agents.nets import StackedMLP
from agents.tabular import Discretizer, TabularConfig, td_update
from agents.validation import show
from sweeper.cli import main
from sweeper.reports.replay import replay
from tests.test_sweep import trials_of

TINY_COMPARISON = """\
sampler: grid
seed: 9
eval_episodes: 2
agents:
  random: {budget: {max_episodes: 2}}
  heuristic_gym: {budget: {max_episodes: 1}}
  heuristic_value: {budget: {max_episodes: 1}}
  mcts:
    fixed: {simulations: 2, max_depth: 5}
    budget: {max_steps: 20}
  sarsa_tabular: {budget: {max_episodes: 2}}
  qlearning_tabular: {budget: {max_episodes: 2}}
  sarsa_linear:
    fixed: {features: tile}
    budget: {max_episodes: 2}
  dqn:
    fixed: {learning_starts: 100, buffer_size: 1000, hidden_size: 16}
    budget: {max_steps: 300}
  ddqn:
    fixed: {learning_starts: 100, buffer_size: 1000, hidden_size: 16}
    budget: {max_steps: 300}
leaderboard: {top: 0}
"""
LEARNERS = {"sarsa_tabular", "qlearning_tabular", "sarsa_linear", "dqn", "ddqn"}


def test_every_agent_runs_through_one_sweep(write_space, results, capsys):
    path = write_space(TINY_COMPARISON, name="tiny_compare")
    assert main(["run", str(path), "--results", str(results), "--workers", "2"]) == 0
    trials = trials_of(results / "tiny_compare", "tiny_compare")
    assert {t.params["agent"] for t in trials} == set(AGENTS)
    assert all(t.state == TrialState.COMPLETE for t in trials)
    for trial in trials:
        folder = results / "tiny_compare" / "trials" / str(trial.number)
        files = {p.name for p in folder.iterdir()}
        assert {"scores.npy", "eval.npy", "config.json", "result.json"} <= files
        learner = trial.params["agent"] in LEARNERS
        assert ("losses.npy" in files) == learner
        assert ("weights.pt" in files) == learner
        assert len(np.load(folder / "eval.npy")) == 2
        record = json.loads((folder / "config.json").read_text())
        assert record["agent"] == trial.params["agent"] == trial.user_attrs["label"]
        # Its learning-curve picture, with or without losses, and its policy replays.
        assert (results / "tiny_compare" / "plots" / "trials" / f"{trial.number}.png").exists()
        replayed = replay(folder, episodes=1)
        if trial.params["agent"] != "random":  # deterministic: the evaluation's first episode
            assert replayed.returns[0] == pytest.approx(replayed.evaluated[0])
    report = capsys.readouterr().out
    assert "mcts" in report and "heuristic_value" in report


def test_a_too_large_table_is_refused_before_allocation():
    with pytest.raises(ConfigError, match=r"takes 256\.0 GiB, over memory_limit_gib \(2\.0\)"):
        TabularConfig(bins_x=64, bins_y=64, bins_vx=32, bins_vy=32, bins_angle=32, bins_omega=16)
    TabularConfig(
        bins_x=64,
        bins_y=64,
        bins_vx=32,
        bins_vy=32,
        bins_angle=32,
        bins_omega=16,
        memory_limit_gib=300.0,
    )  # an explicit, larger limit is the user's call


def test_too_large_tables_are_bad_input_on_the_command_line(tmp_path, capsys):
    out = tmp_path / "never"
    args = ["train", "qlearning_tabular", "--out", str(out)]
    for dim in ("x", "y", "vx", "vy", "angle", "omega"):
        args += ["--set", f"bins_{dim}=40"]
    assert main(args) == 2
    assert "Q-table takes" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("name", ["heuristic_gym", "heuristic_value", "random"])
def test_fixed_policies_are_deterministic_for_a_seed(name):
    spec, config = get_agent(name), make_config(name, {})
    first = spec.train(config, EnvSpec(), 11, Budget(max_episodes=3))
    second = spec.train(config, EnvSpec(), 11, Budget(max_episodes=3))
    assert np.array_equal(first.scores, second.scores) and first.losses is None
    assert np.array_equal(
        evaluate(first.policy, EnvSpec(), 3, 7), evaluate(second.policy, EnvSpec(), 3, 7)
    )


def test_value_heuristic_follows_seed_004s_formula():
    policy = ValueHeuristicPolicy(ValueHeuristicConfig())
    # x=0.5, y=0.5, vx=0.1, vy=-0.3, angle=0.05, omega=0.2, legs up
    obs = np.array([[0.5, 0.5, 0.1, -0.3, 0.05, 0.2, 0.0, 0.0]])
    target = np.clip(0.15 * 0.5 + 0.1, -0.4, 0.4)  # 0.175
    expected = [
        0.15,
        4 * (target - 0.05) - 3 * 0.2,
        0.3 * (1 / (12 * 0.5) + 0.5),
        -4 * (target - 0.05) + 3 * 0.2,
    ]
    assert np.allclose(policy.values(obs)[0], expected)
    assert policy.act(obs)[0] == int(np.argmax(expected)) == 2  # main engine
    obs[0, 7] = 1.0  # a leg on the ground: do nothing
    assert policy.act(obs)[0] == 0


def test_tabular_sarsa_and_q_learning_updates_by_hand():
    table = np.zeros((2, 3))
    table[1] = [1.0, 4.0, 2.0]
    # SARSA: the next action's value (a' = 2 -> 2.0); Q-learning would use max = 4.0
    error = td_update(
        table, (0,), 1, reward=1.0, target_value=table[1][2], terminated=False, alpha=0.5, gamma=0.9
    )
    assert error == pytest.approx(1.0 + 0.9 * 2.0) and table[0, 1] == pytest.approx(0.5 * 2.8)
    error = td_update(table, (0,), 0, 1.0, table[1].max(), False, 0.5, 0.9)
    assert error == pytest.approx(1.0 + 0.9 * 4.0) and table[0, 0] == pytest.approx(2.3)
    # a true terminal state does not bootstrap
    error = td_update(table, (0,), 2, -100.0, table[1].max(), True, 0.5, 0.9)
    assert error == -100.0 and table[0, 2] == -50.0


def test_discretizer_bins_and_clips():
    config = TabularConfig(bins_x=4, low_x=-1.0, high_x=1.0)
    cells = Discretizer(config).cells(
        np.array([[-5.0, 0, 0, 0, 0, 0, 1, 0], [0.6, 0, 0, 0, 0, 0, 0, 1]])
    )
    assert cells[0].tolist() == [0, 3]  # clipped low; 0.6 falls in the 4th of 4 bins
    assert cells[6].tolist() == [1, 0] and cells[7].tolist() == [0, 1]  # leg flags


def test_linear_sarsa_update_matches_seed_000s_equation_3():
    weights = np.zeros((9, 4))
    weights[:, 2] = 0.5
    x = (np.arange(9), np.linspace(0.1, 0.9, 9))  # x(S)
    q = float(x[1] @ weights[:, 2])  # 0.5 * sum(x) = 2.25
    delta = sarsa_update(
        weights, x, 2, reward=1.0, next_q=3.0, terminated=False, alpha=0.1, gamma=0.9
    )
    assert delta == pytest.approx(1.0 + 0.9 * 3.0 - q)
    assert np.allclose(weights[:, 2], 0.5 + 0.1 * delta * x[1])
    assert np.all(weights[:, [0, 1, 3]] == 0)  # only the taken action's weights move


@pytest.mark.parametrize("kind", ["raw", "polynomial", "rbf", "tile"])
def test_linear_features_have_the_declared_size(kind):
    config = LinearSarsaConfig(features=kind)
    features = Features(config, np.random.default_rng(0))
    index, values = features(np.array([0.1, 0.9, -0.2, -0.4, 0.05, 0.0, 1.0, 0.0]))
    assert len(index) == len(values) and index.max() < config.feature_count()
    if kind == "tile":  # one tile per tiling, plus two leg flags and a bias
        assert len(index) == config.tilings + 3 and len(set(index.tolist())) == len(index)


def test_dqn_counts_its_parameters_as_its_network_has_them():
    shapes = [{}, {"layers": 1, "hidden_size": 7}, {"layers": 4, "hidden_size": 33},
              {"hidden_sizes": (125, 100)}]  # fmt: skip
    for config in (DQNConfig(**shape) for shape in shapes):
        assert config.parameter_count(8, 4) == StackedMLP(config.network_sizes(8, 4)).num_params
    # Counted, never built: a billion layers is a number, not a billion-item tuple.
    assert DQNConfig(layers=10**9, hidden_size=2).parameter_count(8, 4) == 6 * 10**9 + 24


@pytest.mark.parametrize("name", list(AGENTS))
def test_no_float_of_any_agent_may_be_nan_or_infinite(name):
    config_type = get_agent(name).config_type
    floats = [key for key, kind in field_types(config_type).items() if kind is float]
    for key in floats:
        for bad in (float("nan"), float("inf"), "-inf", "nan"):
            with pytest.raises(ConfigError, match=rf"^{key}: expected a finite number, got "):
                make_config(name, {key: bad})


def test_values_in_messages_are_short_excerpts():
    with pytest.raises(ConfigError) as error:
        make_config("dqn", {"loss": "x" * 100_000})
    assert len(error.value.message) < 150 and "xxx...xxx" in error.value.message
    nested = [1] * 9
    for _ in range(8):  # 9**9 items if printed whole
        nested = [nested] * 9
    assert len(show(nested)) <= 72 and show(10**5000) == "int too large to show"


@pytest.mark.parametrize(
    ("env", "refused"),
    [
        (EnvSpec("Pendulum-v1"), set(AGENTS)),
        (EnvSpec(kwargs={"continuous": True}), set(AGENTS)),
        (EnvSpec("CartPole-v1"), set(AGENTS) - {"dqn", "ddqn", "random"}),
        (EnvSpec("Taxi-v4"), set(AGENTS) - {"random"}),
        (EnvSpec(kwargs={"enable_wind": True}), set()),
    ],
)
def test_each_agent_says_which_envs_it_can_run_on(env, refused):
    instance = env.make()
    problems = {name: spec.env_problem(env.id, instance) for name, spec in AGENTS.items()}
    instance.close()
    assert {name for name, problem in problems.items() if problem} == refused
    if "dqn" in refused:
        assert problems["dqn"].startswith("dqn needs a ")


def test_memory_sizes_read_in_binary_units():
    assert [format_bytes(n) for n in (512, 2**30, 1.5 * 2**40, 2**70)] == [
        "512 bytes", "1.0 GiB", "1.5 TiB", "over 1024 EiB",
    ]  # fmt: skip
    assert machine_memory() is None or machine_memory() > 2**20


@pytest.mark.parametrize("env_id", ["LunarLander-v3", "CartPole-v1"])
def test_the_quick_action_check_agrees_with_gymnasiums_and_samples_alike(env_id):
    import gymnasium as gym

    from agents.base import QuickDiscrete

    made = EnvSpec(env_id).make()
    quick, plain = made.unwrapped.action_space, gym.make(env_id).unwrapped.action_space
    assert type(quick) is QuickDiscrete and quick == plain and made.action_space is quick
    values = [-1, 0, 1, 3, 4, 2**70, True, 2.0, "1", None, np.int64(1), np.int32(5),
              np.uint8(0), np.array(1), np.array([1]), np.float32(1)]  # fmt: skip
    assert [quick.contains(v) for v in values] == [plain.contains(v) for v in values]
    quick.seed(3)
    plain.seed(3)
    assert [quick.sample() for _ in range(20)] == [plain.sample() for _ in range(20)]
    made.reset(seed=0)
    with pytest.raises(AssertionError):
        made.step(int(quick.n))  # an action out of range is still refused


def _wrappers(env) -> list[str]:
    names = []
    while hasattr(env, "env"):
        names.append(type(env).__name__)
        env = env.env
    return names


def test_an_env_made_without_checks_loses_only_the_checking_wrappers_and_plays_alike():
    from agents.population import Population

    checked, lean = EnvSpec().make(), EnvSpec().make(checks=False)
    assert _wrappers(checked) == ["TimeLimit", "OrderEnforcing", "PassiveEnvChecker"]
    assert _wrappers(lean) == ["TimeLimit"]
    actions = np.random.default_rng(0).integers(0, 4, 1200).tolist()
    played = []
    for env in (checked, lean):
        steps = [env.reset(seed=5)]
        for action in actions:  # past an episode's end: the time limit cuts both alike
            steps.append(env.step(action)[:4])
            if steps[-1][2] or steps[-1][3]:
                steps.append(env.reset())
        played.append(steps)
    assert repr(played[0]) == repr(played[1])

    # the engine keeps the checks on its first member's env only
    class Admitting:  # all that admit asks of a learner
        def admit(self, member, config, seed):
            pass

    population = Population(Admitting(), EnvSpec())  # type: ignore[arg-type]
    first, second = (population.admit(None, seed, Budget(max_steps=1)) for seed in (0, 1))
    assert [_wrappers(population.members[k].env) for k in (first, second)] == [
        _wrappers(checked),
        ["TimeLimit"],
    ]


def _wind_phases(env_id: str, **kwargs) -> list[tuple[int, int]]:
    """The wind and turbulence indices at the start of three consecutive episodes of
    40 no-op steps each (the lander is still in the air: every step advances them)."""
    env = EnvSpec(env_id, kwargs).make()
    phases = []
    env.reset(seed=7)
    for _ in range(3):
        phases.append((int(env.unwrapped.wind_idx), int(env.unwrapped.torque_idx)))
        for _ in range(40):
            env.step(0)
        env.reset()
    return phases


def test_v2s_wind_carries_over_between_episodes_where_v3_draws_it_afresh():
    carried = _wind_phases("LunarLanderCarriedWind-v3")
    fresh = _wind_phases("LunarLander-v3", enable_wind=True)
    assert carried[0] == fresh[0]  # the first phase: v3's own draw from the env's seed
    assert carried[1:] == [(carried[0][0] + 40 * n, carried[0][1] + 40 * n) for n in (1, 2)]
    assert fresh[1] != (fresh[0][0] + 40, fresh[0][1] + 40)
    assert _wind_phases("LunarLanderCarriedWind-v3") == carried  # reproducible from the seed
    instance = EnvSpec("LunarLanderCarriedWind-v3").make()
    problems = {name: spec.env_problem("LunarLanderCarriedWind-v3", instance)
                for name, spec in AGENTS.items()}  # fmt: skip
    assert problems["heuristic_value"] is None and problems["mcts"] is None


@pytest.mark.parametrize("objective", ["eval", "train_last100", "train_best100"])
def test_each_objective_scores_the_trial_by_its_own_measure(tmp_path, objective):
    """``train_best100`` is the peak of the 100-episode moving average of the
    training returns; result.json gives it beside the last 100 and the greedy mean."""
    import pandas as pd

    from sweeper.run.trial import TrialSpec, run_trial

    spec = TrialSpec("random", {}, EnvSpec(), Budget(max_episodes=130), seed=5, eval_seed=6,
                     eval_episodes=3, objective=objective)  # fmt: skip
    outcome = run_trial(spec, tmp_path / "trial")
    scores = np.load(tmp_path / "trial" / "scores.npy")
    peak = pd.Series(scores).rolling(100).mean().max()
    assert outcome.train_best100 == pytest.approx(peak)
    assert outcome.train_last100 == pytest.approx(scores[-100:].mean())
    assert peak >= outcome.train_last100 and len(scores) == 130
    measure = {"eval": outcome.eval_mean, "train_last100": outcome.train_last100,
               "train_best100": outcome.train_best100}  # fmt: skip
    assert outcome.objective == measure[objective]
    result = json.loads((tmp_path / "trial" / "result.json").read_text())
    assert result["train_best100"] == pytest.approx(peak)


def test_best100_of_fewer_episodes_than_the_window_is_their_mean():
    from agents.base import RunResult

    run = RunResult(np.array([1.0, 2.0, 6.0]), None, 3, "max_episodes", 0.0, policy=None)
    assert run.best100_mean == 3.0
    assert math.isnan(RunResult(np.zeros(0), None, 0, "x", 0.0, policy=None).best100_mean)


def test_optimizer_lr_is_the_rate_adam_steps_with_whatever_lr_says():
    """Diallo & Chupik's hypothesised template: lr searched and recorded, the
    optimizer stepping with a constant. lr 1e-7 with optimizer_lr 5e-4 trains bit
    for bit as lr 5e-4; without it, lr 1e-7 is another run."""
    base = {"learning_starts": 64, "buffer_size": 500, "hidden_size": 16, "batch_size": 16}
    dqn = get_agent("dqn")

    def run(**values):
        return dqn.train(make_config("dqn", {**base, **values}), EnvSpec(), 3,
                         Budget(max_steps=600))  # fmt: skip

    template, plain, tiny_lr = run(lr=1e-7, optimizer_lr=5e-4), run(lr=5e-4), run(lr=1e-7)
    assert np.array_equal(template.scores, plain.scores)
    assert all(np.array_equal(template.weights[k], plain.weights[k]) for k in plain.weights)
    assert not all(np.array_equal(tiny_lr.weights[k], plain.weights[k]) for k in plain.weights)
    with pytest.raises(ConfigError, match="optimizer_lr"):
        make_config("dqn", {"optimizer_lr": 0})
