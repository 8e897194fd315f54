"""MCTS and the LunarLander snapshot it plans with."""

from __future__ import annotations

import numpy as np
import pytest

from agents import Budget, EnvSpec, get_agent, make_config
from agents.heuristics import ValueHeuristicConfig, ValueHeuristicPolicy
from agents.lander_state import restore, snapshot
from agents.mcts import MCTSConfig, MCTSPolicy

HEURISTIC = ValueHeuristicPolicy(ValueHeuristicConfig())


def advance(env, obs, until: str):
    """Fly with the heuristic until 30 steps in ("flight") or a leg touches ("ground")."""
    for step in range(1000):
        if (until == "flight" and step == 30) or (until == "ground" and (obs[6] or obs[7])):
            return obs
        obs, _, terminated, truncated, _ = env.step(int(HEURISTIC.act(obs[None])[0]))
        assert not (terminated or truncated), "the episode ended before the snapshot point"
    raise AssertionError("never reached the snapshot point")


def replay(env, actions):
    out = []
    for action in actions:
        obs, reward, terminated, truncated, _ = env.step(int(action))
        out.append((obs.copy(), reward, terminated, truncated))
        if terminated or truncated:
            break
    return out


@pytest.mark.parametrize("wind", [False, True])
@pytest.mark.parametrize("until", ["flight", "ground"])
def test_restoring_a_snapshot_and_replaying_gives_the_same_trajectory(wind, until):
    spec = EnvSpec(kwargs={"enable_wind": wind})
    real = spec.make()
    advance(real, real.reset(seed=2)[0], until)
    state = snapshot(real)
    actions = np.random.default_rng(0).integers(0, 4, 60)
    model, other = spec.make(), spec.make()
    model.reset(seed=5)
    other.reset(seed=6)  # a different terrain before the restore
    restore(model, state)
    first = replay(model, actions)  # this model now has ground contacts, history...
    restore(model, state)
    again = replay(model, actions)
    restore(other, state)
    elsewhere = replay(other, actions)
    for run in (again, elsewhere):
        assert len(run) == len(first) > 10
        for a, b in zip(first, run, strict=True):
            assert np.array_equal(a[0], b[0]) and a[1:] == b[1:]
    if until == "flight":
        # In flight the restored model follows the real env closely; on the
        # ground contact history differs (it is a model, not a copy).
        restore(model, state)
        assert np.allclose(
            replay(model, actions[:5])[0][0], replay(real, actions[:5])[0][0], atol=1e-3
        )


def test_snapshot_restores_the_random_generator_and_contact_flags():
    spec = EnvSpec()
    env = spec.make()
    obs = advance(env, env.reset(seed=1)[0], "ground")
    state = snapshot(env)
    assert state.contacts == (bool(obs[6]), bool(obs[7]))
    draws = env.unwrapped.np_random.random(3)
    restore(env, state)
    assert np.array_equal(env.unwrapped.np_random.random(3), draws)
    assert (
        env.unwrapped.legs[0].ground_contact,
        env.unwrapped.legs[1].ground_contact,
    ) == state.contacts


def test_mcts_with_a_simulation_budget_is_deterministic():
    config = MCTSConfig(simulations=8, max_depth=10)
    env = EnvSpec()
    runs = [get_agent("mcts").train(config, env, 3, Budget(max_steps=40)) for _ in range(2)]
    assert runs[0].steps == runs[1].steps == 40
    first, second = MCTSPolicy(config, env), MCTSPolicy(config, env)
    real = env.make()
    obs, _ = real.reset(seed=4)
    actions = [first.act_env(real, obs), second.act_env(real, obs)]
    assert actions[0] == actions[1] and 0 <= actions[0] < 4
    assert first.simulations_run == 8


def test_mcts_leaf_kinds_and_time_budget_run():
    env = EnvSpec()
    real = env.make()
    obs, _ = real.reset(seed=0)
    for values in (
        {"leaf": "heuristic_rollout", "rollout_steps": 3, "simulations": 4},
        {"per_action": "ms", "time_ms": 5.0},
    ):
        policy = MCTSPolicy(make_config("mcts", values), env)
        assert 0 <= policy.act_env(real, obs) < 4
        assert policy.simulations_run >= 1


def test_a_simulation_expands_a_node_by_every_action_valued_by_the_heuristic():
    """Diallo & Chupik's steps 2-4: expand by every action, assign each Q from the
    heuristic, back the node's best value up to the root."""
    from agents.mcts import Node

    env = EnvSpec()
    real = env.make()
    obs, _ = real.reset(seed=4)
    policy = MCTSPolicy(MCTSConfig(simulations=1), env)
    root = Node(snapshot(real), obs)
    policy.simulate(root)
    assert sorted(root.children) == [0, 1, 2, 3] and root.visits == 4
    for action, child in root.children.items():
        expected = child.reward + policy.config.gamma * policy.leaf_value(child)
        assert root.action_values[action] == pytest.approx(expected)
        assert root.action_visits[action] == 1 and not child.children
    chosen = policy.select(root)
    policy.simulate(root)
    grown = root.children[chosen]
    assert sorted(grown.children) == [0, 1, 2, 3]  # the selected child, whole
    assert sum(bool(child.children) for child in root.children.values()) == 1
    backed = grown.reward + policy.config.gamma * max(grown.action_values.values())
    first = grown.reward + policy.config.gamma * policy.leaf_value(grown)
    assert root.action_values[chosen] == pytest.approx((first + backed) / 2)
    assert root.action_visits[chosen] == 2


def test_uct_expansion_grows_one_action_per_simulation():
    from agents.mcts import Node

    env = EnvSpec()
    real = env.make()
    obs, _ = real.reset(seed=4)
    policy = MCTSPolicy(MCTSConfig(simulations=1, expand="one"), env)
    root = Node(snapshot(real), obs)
    for grown in range(1, 5):
        policy.simulate(root)
        assert len(root.children) == grown


def test_step_3_read_literally_assigns_the_heuristics_action_values_with_no_model_step():
    """``node_q: heuristic``: an expanded node's Q(s, a) is V_h(s, a) at the node
    itself; a child is stepped into only when a later simulation selects it."""
    from agents.mcts import Node, heuristic_values

    env = EnvSpec()
    real = env.make()
    obs, _ = real.reset(seed=4)
    policy = MCTSPolicy(MCTSConfig(simulations=1, node_q="heuristic", leaf_scale=2.0), env)
    steps = []
    model_step = policy.model.step
    policy.model.step = lambda action: steps.append(action) or model_step(action)
    root = Node(snapshot(real), obs)
    policy.simulate(root)
    at_root = 2.0 * heuristic_values(policy.heuristic, obs)
    assert steps == [] and not root.children
    assert [root.action_values[a] for a in range(4)] == pytest.approx(list(at_root))
    assert root.visits == 4 and all(root.action_visits[a] == 1 for a in range(4))
    chosen = policy.select(root)
    policy.simulate(root)
    assert steps == [chosen] and list(root.children) == [chosen]  # one model step
    child = root.children[chosen]
    at_child = 2.0 * heuristic_values(policy.heuristic, child.obs)
    assert [child.action_values[a] for a in range(4)] == pytest.approx(list(at_child))
    backed = child.reward + policy.config.gamma * at_child.max()
    assert root.action_values[chosen] == pytest.approx((at_root[chosen] + backed) / 2)
    assert root.action_visits[chosen] == 2
    policy.model.step = model_step
    assert 0 <= policy.act_env(real, obs) < 4  # a whole decision plays
