"""The learning rule on hand-computed tensors: TD targets, Double DQN, losses, Adam."""

from __future__ import annotations

import itertools

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import Budget, EnvSpec, make_config
from agents.dqn import _Population, next_state_value, td_loss, td_target
from agents.nets import StackedAdam, StackedMLP, TrainableParams


def test_td_target_bootstraps_unless_terminated():
    rewards = torch.tensor([[1.0, -2.0, 0.5]])
    terminated = torch.tensor([[0.0, 1.0, 0.0]])
    next_value = torch.tensor([[10.0, 10.0, -4.0]])
    gamma = torch.tensor([[0.9]])
    expected = torch.tensor([[1.0 + 0.9 * 10.0, -2.0, 0.5 + 0.9 * -4.0]])
    assert torch.allclose(td_target(rewards, terminated, next_value, gamma), expected)


def test_dqn_next_value_is_max_of_target_network():
    q_target = torch.tensor([[1.0, 5.0, 3.0], [-1.0, -2.0, -0.5]])
    assert torch.equal(next_state_value(q_target), torch.tensor([5.0, -0.5]))


def test_double_dqn_next_value_uses_online_argmax_evaluated_by_target():
    q_target = torch.tensor([[1.0, 5.0, 3.0], [-1.0, -2.0, -0.5]])
    q_online = torch.tensor([[9.0, 0.0, 0.0], [0.0, 7.0, 0.0]])
    # online picks actions 0 and 1; the target network's values for them:
    assert torch.equal(next_state_value(q_target, q_online), torch.tensor([1.0, -2.0]))


def test_double_dqn_target_on_a_hand_computed_batch():
    q_target = torch.tensor([[[2.0, 4.0]], [[2.0, 4.0]]])  # [K=2, B=1, A=2]
    q_online = torch.tensor([[[1.0, 0.0]], [[1.0, 0.0]]])
    reward, terminated, gamma = (
        torch.tensor([[1.0], [1.0]]),
        torch.zeros(2, 1),
        torch.tensor([[0.5], [0.5]]),
    )
    dqn = td_target(reward, terminated, next_state_value(q_target), gamma)
    ddqn = td_target(reward, terminated, next_state_value(q_target, q_online), gamma)
    assert dqn.flatten().tolist() == [3.0, 3.0]  # 1 + 0.5 * max(2, 4)
    assert ddqn.flatten().tolist() == [2.0, 2.0]  # 1 + 0.5 * Q_target(s', argmax online = 0)


def test_td_loss_mse_and_huber():
    q = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    target = torch.tensor([[0.5, 3.0], [0.5, 3.0]])
    huber = torch.tensor([[False], [True]])
    loss = td_loss(q, target, huber)
    assert loss[0].item() == pytest.approx((0.25 + 9.0) / 2)  # squared error
    assert loss[1].item() == pytest.approx((0.125 + 2.5) / 2)  # 0.5 e^2 below 1, |e| - 0.5 above
    assert torch.equal(td_loss(q, target), torch.tensor([(0.25 + 9.0) / 2] * 2))


def _torch_mlp(net: StackedMLP, params: torch.Tensor, agent: int) -> torch.nn.Sequential:
    sizes = net.sizes
    layers: list[torch.nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        layers.append(torch.nn.Linear(fan_in, fan_out))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    model = torch.nn.Sequential(*layers)
    model.load_state_dict(net.state_dict(params, agent))
    return model


def test_stacked_mlp_matches_plain_torch_and_numpy():
    net = StackedMLP([8, 16, 12, 4])
    params = net.init([torch.Generator().manual_seed(s) for s in (1, 2)])
    x = torch.randn(2, 5, 8)
    out = net.forward(params, x)
    for agent in range(2):
        plain = _torch_mlp(net, params, agent)(x[agent])
        assert torch.allclose(out[agent], plain, atol=1e-6)
    numpy_out = net.forward_numpy(params.numpy(), x.numpy())
    assert np.allclose(numpy_out, out.detach().numpy(), atol=1e-5)
    reloaded = net.load_state_dict(net.state_dict(params, 1))
    assert torch.equal(reloaded[0], params[1])


def test_stacked_adam_matches_torch_adam_per_agent_learning_rate():
    net = StackedMLP([3, 5, 2])
    initial = net.init([torch.Generator().manual_seed(s) for s in (3, 4)])
    lrs = [1e-2, 3e-3]
    stacked = TrainableParams(net, initial)
    optimizer = StackedAdam(stacked, lrs)
    plains = [_torch_mlp(net, initial, k) for k in range(2)]
    torch_opts = [
        torch.optim.Adam(m.parameters(), lr=lr) for m, lr in zip(plains, lrs, strict=True)
    ]
    generator = torch.Generator().manual_seed(0)
    for _ in range(5):
        x = torch.randn(2, 7, 3, generator=generator)
        y = torch.randn(2, 7, 2, generator=generator)
        stacked.zero_grad()
        ((net.forward(stacked.layers, x) - y) ** 2).mean(dim=(1, 2)).sum().backward()
        optimizer.step()
        for k, (model, opt) in enumerate(zip(plains, torch_opts, strict=True)):
            opt.zero_grad()
            ((model(x[k]) - y[k]) ** 2).mean().backward()
            opt.step()
    for k, model in enumerate(plains):
        expected = net.load_state_dict(model.state_dict())[0]
        assert torch.allclose(stacked.flat[k], expected, atol=1e-6)


def test_stacked_adam_leaves_inactive_agents_untouched():
    net = StackedMLP([3, 4, 2])
    stacked = TrainableParams(net, net.init([torch.Generator().manual_seed(s) for s in (1, 2)]))
    before = stacked.flat.clone()
    optimizer = StackedAdam(stacked, [0.1, 0.1])
    stacked.zero_grad()
    net.forward(stacked.layers, torch.randn(2, 4, 3)).sum().backward()
    optimizer.step(np.array([True, False]))
    assert not torch.equal(stacked.flat[0], before[0])
    assert torch.equal(stacked.flat[1], before[1])
    assert optimizer.steps.tolist() == [1, 0]


class AlternatingEnv(gym.Env):
    """Even episodes terminate after 3 steps; odd ones run until the 5-step time limit."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self):
        self.episode = -1
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode += 1
        self.t = 0
        return np.array([0.0, self.episode % 2], dtype=np.float32), {}

    def step(self, action):
        self.t += 1
        terminated = self.episode % 2 == 0 and self.t == 3
        return np.array([self.t, self.episode % 2], dtype=np.float32), 1.0, terminated, False, {}


gym.register("AlternatingTest-v0", entry_point=AlternatingEnv, max_episode_steps=5)


def test_truncation_is_stored_as_non_terminal_and_termination_as_terminal():
    config = make_config("dqn", {"learning_starts": 10_000, "buffer_size": 1000})
    population = _Population(
        [config], [0], EnvSpec("AlternatingTest-v0"), Budget(max_episodes=6), None, "cpu"
    )
    population.run()
    assert population.scores[0] == [3.0, 5.0, 3.0, 5.0, 3.0, 5.0]
    size = int(population.replay.size[0])
    terminated = population.replay.terminated[population.replay.segment(0)][:size].tolist()
    # Only the last transition of each terminating episode is terminal; the
    # truncated ones bootstrap (stored as non-terminal).
    assert terminated == [0, 0, 1, 0, 0, 0, 0, 0] * 3
