"""The learning rule on hand-computed arrays: TD targets, Double DQN, losses and their
gradients, the hand-written backward pass, Adam."""

from __future__ import annotations

import contextlib
import itertools

import gymnasium as gym
import numpy as np
import pytest
import torch

from agents import Budget, EnvSpec, make_config
from agents.dqn import DQNLearner, flushing_denormals, next_state_value, td_loss, train
from agents.nets import StackedAdam, StackedMLP
from agents.population import Population
from agents.replay import Generators


def _f32(rows) -> np.ndarray:
    return np.array(rows, dtype=np.float32)


def _td_targets(rewards, terminated, next_value, gamma) -> np.ndarray:
    """The targets td_loss trains towards, read back from its gradient: with q = 0
    and squared error the gradient at the action taken is -2 target / B."""
    rewards = _f32(rewards)
    q = np.zeros((*rewards.shape, 2), dtype=np.float32)
    actions = np.ones(rewards.shape, dtype=np.float32)
    huber = np.zeros(len(rewards), dtype=bool)
    _, grad = td_loss(q, actions, rewards, _f32(terminated), _f32(next_value), _f32(gamma), huber)
    assert not grad[:, :, 0].any(), "only the action taken has a gradient"
    return grad[:, :, 1] * -rewards.shape[1] / 2


def test_td_target_bootstraps_unless_terminated():
    targets = _td_targets([[1.0, -2.0, 0.5]], [[0.0, 1.0, 0.0]], [[10.0, 10.0, -4.0]], [0.9])
    assert np.allclose(targets, [[1.0 + 0.9 * 10.0, -2.0, 0.5 + 0.9 * -4.0]])


def test_dqn_next_value_is_max_of_target_network():
    q_target = np.array([[1.0, 5.0, 3.0], [-1.0, -2.0, -0.5]])
    assert next_state_value(q_target).tolist() == [5.0, -0.5]


def test_double_dqn_next_value_uses_online_argmax_evaluated_by_target():
    q_target = np.array([[1.0, 5.0, 3.0], [-1.0, -2.0, -0.5]])
    q_online = np.array([[9.0, 0.0, 0.0], [0.0, 7.0, 0.0]])
    # online picks actions 0 and 1; the target network's values for them:
    assert next_state_value(q_target, q_online).tolist() == [1.0, -2.0]


def test_double_dqn_target_on_a_hand_computed_batch():
    q_target = np.array([[[2.0, 4.0]], [[2.0, 4.0]]])  # [K=2, B=1, A=2]
    q_online = np.array([[[1.0, 0.0]], [[1.0, 0.0]]])
    reward, terminated, gamma = np.ones((2, 1)), np.zeros((2, 1)), [0.5, 0.5]
    dqn = _td_targets(reward, terminated, next_state_value(q_target), gamma)
    ddqn = _td_targets(reward, terminated, next_state_value(q_target, q_online), gamma)
    assert dqn.flatten().tolist() == [3.0, 3.0]  # 1 + 0.5 * max(2, 4)
    assert ddqn.flatten().tolist() == [2.0, 2.0]  # 1 + 0.5 * Q_target(s', argmax online = 0)


def test_td_loss_mse_and_huber_and_their_gradients():
    # Two agents, two draws, three actions; q = 0 and targets 0.5 and 3 (r, no bootstrap).
    q = np.zeros((2, 2, 3), dtype=np.float32)
    actions = _f32([[2, 0], [1, 1]])
    rewards, terminated = _f32([[0.5, 3.0], [0.5, 3.0]]), np.ones((2, 2), dtype=np.float32)
    huber = np.array([False, True])
    loss, grad = td_loss(q, actions, rewards, terminated, rewards, _f32([0.9, 0.9]), huber)
    assert loss[0] == pytest.approx((0.25 + 9.0) / 2)  # squared error
    assert loss[1] == pytest.approx((0.125 + 2.5) / 2)  # 0.5 e^2 below 1, |e| - 0.5 above
    mse_loss, _ = td_loss(
        q, actions, rewards, terminated, rewards, _f32([0.9, 0.9]), np.zeros(2, dtype=bool)
    )
    assert mse_loss.tolist() == [(0.25 + 9.0) / 2] * 2
    # The gradients are autograd's for the same losses, at the actions taken only.
    q_t = torch.zeros(2, 2, 3, dtype=torch.float64, requires_grad=True)
    taken = q_t.gather(2, torch.from_numpy(actions).long()[:, :, None])[:, :, 0]
    target = torch.from_numpy(rewards).double()
    squared = ((taken - target) ** 2).mean(1)
    smooth = torch.nn.functional.smooth_l1_loss(taken, target, reduction="none").mean(1)
    (squared[0] + smooth[1]).backward()
    assert np.allclose(grad, q_t.grad.numpy())


def test_td_loss_is_numpys_arithmetic_bit_for_bit():
    # The compiled pass against the same formula as whole-array numpy operations, in
    # float32, on random batches with terminals, mixed losses and a non-finite value.
    rng = np.random.default_rng(3)
    k, b, n = 5, 64, 4
    q = rng.standard_normal((k, b, n), dtype=np.float32) * 30
    actions = rng.integers(0, n, (k, b)).astype(np.float32)
    rewards = rng.standard_normal((k, b), dtype=np.float32) * 100
    terminated = (rng.random((k, b)) < 0.2).astype(np.float32)
    next_value = rng.standard_normal((k, b), dtype=np.float32) * 50
    next_value[4, 7], terminated[4, 7] = np.inf, 0.0
    gamma = rng.uniform(0.8, 0.999, k).astype(np.float32)
    huber = np.array([False, True, False, True, False])
    with np.errstate(invalid="ignore"):
        loss, grad = td_loss(q, actions, rewards, terminated, next_value, gamma, huber)
        target = rewards + gamma[:, None] * (1.0 - terminated) * next_value
        taken = actions.astype(np.int64)[:, :, None]
        error = np.take_along_axis(q, taken, 2)[:, :, 0] - target
        per_draw = np.where(huber[:, None], np.clip(error, -1.0, 1.0) * (1.0 / b),
                            error * (2.0 / b))  # fmt: skip
    expected = np.zeros_like(q)
    np.put_along_axis(expected, taken, per_draw[:, :, None], 2)
    assert grad.dtype == np.float32 and grad.tobytes() == expected.tobytes()
    assert np.array_equal(loss[[0, 2]], (error[[0, 2]] ** 2).mean(-1))
    assert np.isfinite(loss[:4]).all() and not np.isfinite(loss[4])  # what stops a diverging agent


@pytest.mark.parametrize("width", [1, 7, 48, 100, 129, 256])
def test_the_losses_mean_is_numpys_mean_bit_for_bit(width):
    from agents.dqn import _mean_over_last

    rng = np.random.default_rng(width)
    values = rng.standard_normal((6, width)) * 10.0 ** rng.integers(-3, 9, (6, 1))
    values = values.astype(np.float32)
    values[5, 0] = np.inf
    assert _mean_over_last(values).tobytes() == values.mean(-1).tobytes()


@pytest.mark.parametrize("width", [1, 7, 8, 64, 127, 128, 129, 136, 1000, 4097, 100_003])
def test_the_compiled_loss_is_td_losses_bit_for_bit(width):
    # agents.kernels._td_loss (inside the compiled gradient step) against the numpy
    # losses it stands for: both losses, widths on both sides of numpy's blocks of 8
    # and 128 and its halving above 128, values over twelve orders of magnitude.
    from agents.dqn import td_losses
    from agents.kernels import _td_loss

    rng = np.random.default_rng(width)
    error = rng.standard_normal((4, width)) * 10.0 ** rng.integers(-6, 6, (4, 1))
    error = error.astype(np.float32)
    error[3, 0] = np.nan
    huber = np.array([False, True, False, True])
    with np.errstate(invalid="ignore"):
        expected = td_losses(error, huber)
    ours = np.array([_td_loss(row, flag) for row, flag in zip(error, huber, strict=True)],
                    dtype=np.float32)  # fmt: skip
    assert ours.tobytes() == expected.tobytes()


@pytest.mark.parametrize("beta", [0.9, 0.999, 0.5, 0.0])
def test_adams_bias_correction_table_is_numpys_formula(beta):
    # The compiled step reads 1 - beta ** step from a table, its last entry standing
    # for every later step: against numpy's formula over millions of steps.
    from agents.nets import bias_corrections

    table = bias_corrections(beta)
    steps = np.arange(3_000_000, dtype=np.int64)
    expected = 1 - beta**steps
    assert table[np.minimum(steps, len(table) - 1)].tobytes() == expected.tobytes()
    assert len(table) < 50_000 and not table.flags.writeable
    with pytest.raises(ValueError, match=r"Adam's beta: expected a number in \[0, 1\), got 1.0"):
        bias_corrections(1.0)


def test_a_gradient_step_refuses_a_member_it_cannot_sample_and_changes_nothing():
    # learn_group checks every due member before it draws or changes anything: a
    # ring emptied (a member's place reused before it stored anything) is refused
    # with ReplayRing.sample's own message, and so is a member of another group.
    sizes, configs = (8, 32, 32, 4), [make_config("dqn", {"batch_size": 8})] * 3
    (group, _), replay, (rngs, _) = _twin_groups(sizes, 8, configs)
    generators = Generators.of(rngs[:3])
    replay.size[2] = 0
    states = [rng.bit_generator.state for rng in rngs]
    before = [group.online.copy(), group.optimizer.steps.copy()]
    with pytest.raises(ValueError, match="agent 2 has an empty replay buffer"):
        group.learn(np.array([0, 2]), replay, generators)
    with pytest.raises(ValueError, match="not all in the 1 generators given"):
        group.learn(np.array([0, 1]), replay, Generators.of(rngs[:1]))
    with pytest.raises(ValueError, match="member 3 is not in this shape group"):
        group.learn(np.array([0, 3]), replay, generators)  # its row would be past the last
    assert group.online.tobytes() == before[0].tobytes()
    assert group.optimizer.steps.tolist() == before[1].tolist() == [0, 0, 0]
    assert [rng.bit_generator.state for rng in rngs] == states  # nothing drawn
    assert np.isfinite(group.learn(np.array([0, 1]), replay, generators)).all()
    assert group.optimizer.steps.tolist() == [1, 1, 0]


def _torch_mlp(net: StackedMLP, params: np.ndarray, agent: int) -> torch.nn.Sequential:
    sizes = net.sizes
    layers: list[torch.nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(itertools.pairwise(sizes)):
        layers.append(torch.nn.Linear(fan_in, fan_out))
        if i < len(sizes) - 2:
            layers.append(torch.nn.ReLU())
    model = torch.nn.Sequential(*layers)
    model.load_state_dict(net.state_dict(params, agent))
    return model


def test_stacked_mlp_matches_plain_torch():
    net = StackedMLP([8, 16, 12, 4])
    params = net.init([torch.Generator().manual_seed(s) for s in (1, 2)]).numpy()
    x = np.random.default_rng(0).standard_normal((2, 5, 8)).astype(np.float32)
    out = net.forward(params, x)
    for agent in range(2):
        plain = _torch_mlp(net, params, agent)(torch.from_numpy(x[agent])).detach().numpy()
        assert np.allclose(out[agent], plain, atol=1e-6)
    reloaded = net.load_state_dict(net.state_dict(params, 1))
    assert np.array_equal(reloaded[0].numpy(), params[1])


def test_hand_written_backward_matches_autograd_per_agent():
    net = StackedMLP([6, 16, 12, 3])
    params = net.init([torch.Generator().manual_seed(s) for s in (5, 6, 7)]).numpy()
    rng = np.random.default_rng(1)
    x = rng.standard_normal((3, 9, 6)).astype(np.float32)
    upstream = rng.standard_normal((3, 9, 3)).astype(np.float32)
    grad = np.full_like(params, np.nan)  # every entry must be written
    layers = net.views(params)
    net.backward(layers, net.activations(layers, x), upstream, net.views(grad))
    for agent in range(3):
        model = _torch_mlp(net, params, agent)
        (model(torch.from_numpy(x[agent])) * torch.from_numpy(upstream[agent])).sum().backward()
        expected = net.load_state_dict({k: v.grad for k, v in model.named_parameters()})[0]
        assert np.allclose(grad[agent], expected.numpy(), atol=1e-5)


def test_forward_and_backward_are_numpys_arithmetic_bit_for_bit():
    # The compiled bias, ReLU, ReLU-gradient and bias-gradient passes against the same
    # steps as whole-array numpy operations, with a NaN agent and exact zeros in the mix.
    net = StackedMLP([8, 32, 16, 4])
    params = net.init([torch.Generator().manual_seed(s) for s in (1, 2, 3)]).numpy()
    params[2, :50] = np.nan  # a diverged agent: its NaNs go where numpy's go
    rng = np.random.default_rng(4)
    x = rng.standard_normal((3, 33, 8)).astype(np.float32)
    x[:, :3] = 0.0
    upstream = rng.standard_normal((3, 33, 4)).astype(np.float32)
    layers = net.views(params)
    expected = [x]
    for i, (weight, bias) in enumerate(layers):
        h = np.matmul(expected[-1], weight) + bias
        expected.append(h if i == len(layers) - 1 else np.maximum(h, 0.0))
    outputs = net.activations(layers, x)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(outputs, expected, strict=True))
    want, g = np.empty_like(params), upstream
    for i in range(len(layers) - 1, -1, -1):
        weight_grad, bias_grad = net.views(want)[i]
        weight_grad[...] = np.matmul(expected[i].swapaxes(1, 2), g)
        bias_grad[...] = np.sum(g, axis=1, keepdims=True)
        if i:
            g = np.matmul(g, layers[i][0].swapaxes(1, 2)) * (expected[i] > 0)
    grad = np.full_like(params, 7.0)
    with np.errstate(invalid="ignore"):
        net.backward(layers, outputs, upstream, net.views(grad))
    assert grad.tobytes() == want.tobytes()


def test_the_next_states_value_is_numpys_max():
    rng = np.random.default_rng(5)
    q = rng.standard_normal((4, 50, 4)).astype(np.float32)
    for value, share in ((np.nan, 0.05), (1.0, 0.2), (0.0, 0.1), (-0.0, 0.1)):
        q[rng.random(q.shape) < share] = value  # ties, NaNs and zeros of both signs
    # equal to numpy's as floats (its vector lanes may give a zero maximum either sign)
    assert np.array_equal(next_state_value(q), q.max(-1), equal_nan=True)
    rows = q.reshape(-1, 4)
    assert np.array_equal(next_state_value(rows), rows.max(-1), equal_nan=True)  # any shape


def _twin_groups(sizes, batch_size, configs):
    """Two ``_Group``s of the same members and weights, a ReplayRing of random transitions
    (with terminals) for them, and their generators, twice."""
    from agents.dqn import _Group, _NetState
    from agents.replay import ReplayRing

    groups = (_Group(sizes, batch_size), _Group(sizes, batch_size))
    for member, config in enumerate(configs):
        params = StackedMLP(sizes).init([torch.Generator().manual_seed(member)])
        for group in groups:
            state = _NetState(params.clone(), params.clone() * 0.9, torch.zeros_like(params),
                              torch.zeros_like(params), 0)  # fmt: skip
            group.add(member, config, state)
    obs_dim = sizes[0]
    replay = ReplayRing([300] * len(configs), obs_dim)
    rng = np.random.default_rng(7)
    members = np.arange(len(configs))
    for _ in range(300):
        obs = rng.standard_normal((len(configs), obs_dim)).astype(np.float32)
        replay.add(members, obs, rng.integers(0, sizes[-1], len(configs)),
                   rng.standard_normal(len(configs)) * 10, obs + 0.1,
                   rng.random(len(configs)) < 0.1)  # fmt: skip
    rngs = [[np.random.default_rng(100 + k) for k in members] for _ in groups]
    return groups, replay, rngs  # kept alive by the caller while Generators.of(them) is used


@pytest.mark.parametrize("sizes, batch", [((8, 32, 32, 4), 32), ((8, 48, 40, 24, 4), 16),
                                          ((8, 128, 128, 4), 128)])  # fmt: skip
def test_the_compiled_gradient_step_is_the_numpy_passes_bit_for_bit(sizes, batch):
    # The one compiled pass of a group's gradient step against the numpy passes it
    # replaces, step after step: DQN and Double DQN, squared and Huber losses, a
    # discount each, the whole group due and part of it, and a member that diverges.
    configs = [make_config("dqn", {"gamma": gamma, "double": double, "loss": loss,
                                   "lr": lr, "batch_size": batch})
               for gamma, double, loss, lr in ((0.99, False, "mse", 1e-3),
                                               (0.9, True, "huber", 5e-3),
                                               (0.999, True, "mse", 1e-4),
                                               (0.95, False, "huber", 2e-3))]  # fmt: skip
    (fused, reference), replay, (rngs_fused, rngs_reference) = _twin_groups(sizes, batch, configs)
    for group in (fused, reference):
        group.online[3, :40] = 3e38  # member 3 overflows to inf and NaN
    for step, due in enumerate(([0, 1, 2, 3], [1, 3], [0, 1, 2, 3], [2], [0, 2, 3]) * 2):
        due = np.array(due)
        losses = fused.learn(due, replay, Generators.of(rngs_fused))
        expected = reference.reference_learn(due, replay, Generators.of(rngs_reference))
        assert losses.tobytes() == expected.tobytes(), f"losses at step {step}"
        for name in ("params", "exp_avg", "exp_avg_sq"):
            ours = getattr(fused.optimizer, name).numpy()
            theirs = getattr(reference.optimizer, name).numpy()
            assert ours.tobytes() == theirs.tobytes(), f"{name} at step {step}"
        assert fused.optimizer.steps.tolist() == reference.optimizer.steps.tolist()
    assert not np.isfinite(losses[-1]) and np.isfinite(losses[:-1]).all()


def test_the_compiled_greedy_pass_is_numpys_forward_and_argmax():
    # One call for every shape group: members of two shapes interleaved by id, one
    # gone, one diverged (numpy's argmax takes the first NaN), ticks where all and
    # where some act; against each member's own row through StackedMLP.forward.
    learner = DQNLearner(EnvSpec())
    shapes = [{"hidden_size": 64}, {"hidden_size": 32, "batch_size": 32}]
    for k in range(6):
        learner.admit(k, make_config("dqn", shapes[k % 2]), seed=k)
    learner.release(np.array([2]))
    learner.epsilon[:] = 0.0  # greedy: explore draws, but never below 0

    def place(k: int):
        group = learner.groups[int(learner.in_group[k])]
        return group, int(np.searchsorted(group.members, k))

    group, row = place(4)
    group.online[row, -4:] = np.nan
    rng = np.random.default_rng(1)
    for members in ([0, 1, 3, 4, 5], [1, 4], [5]) * 5:
        obs = rng.standard_normal((len(members), 8)).astype(np.float32)
        expected = []
        for k, observation in zip(members, obs, strict=True):
            group, row = place(k)
            x = np.zeros((len(group.members), 1, 8), dtype=np.float32)
            x[row, 0] = observation
            expected.append(int(group.net.forward(group.online_layers, x)[row, 0].argmax()))
        assert learner.act(np.array(members), obs).tolist() == expected
    assert learner.act(np.array([4]), obs)[0] == 0  # the diverged member: NaN first
    with pytest.raises(ValueError, match="not in the population"):
        learner.act(np.array([1, 2]), np.zeros((2, 8), dtype=np.float32))
    with pytest.raises(ValueError, match=r"expected observations of shape \(2, 8\)"):
        learner.act(np.array([1, 3]), np.zeros((2, 7), dtype=np.float32))


@pytest.mark.parametrize("n_actions", [1, 2, 3, 4, 7, 2**31 + 1, 3_000_000_000, 2**32])
def test_compiled_exploration_draws_what_the_generators_own_calls_draw(n_actions):
    # agents.kernels.explore against ``if rng.random() < eps: a = rng.integers(n)``,
    # member by member, from the same Generator objects' states: every branch of
    # numpy's bounded draw (none for one action, a word taken whole at 2**32, and
    # Lemire's rejection, frequent at 3e9), Python draws of 32-bit words in between
    # (the bit generator's half-word buffer is shared), and members left out of a
    # tick whose generators must not move.
    from agents.kernels import explore

    members = np.array([0, 2, 3])
    rngs = [np.random.default_rng(40 + k) for k in range(4)]
    twins = [np.random.default_rng(40 + k) for k in range(4)]
    table = Generators.of(rngs)
    epsilon = np.array([1.0, 0.0, 0.5, 0.25])
    for tick in range(200):
        actions = np.full(len(members), -1, dtype=np.int64)
        explore(members, *table, epsilon, n_actions, actions)
        expected = [twins[k].integers(n_actions) if twins[k].random() < epsilon[k] else -1
                    for k in members.tolist()]  # fmt: skip
        assert actions.tolist() == expected, f"tick {tick}"
        if tick % 3 == 0:
            assert rngs[3].integers(1 << 16) == twins[3].integers(1 << 16)
    for rng, twin in zip(rngs, twins, strict=True):
        assert rng.bit_generator.state == twin.bit_generator.state
    assert rngs[1].bit_generator.state == np.random.default_rng(41).bit_generator.state


@pytest.mark.parametrize("agents, params", [(5, 1476), (3, 4933), (2, 37)])
def test_the_compiled_polyak_step_is_torchs_lerp_bit_for_bit(agents, params):
    # agents.kernels.polyak_rows against Tensor.lerp_ (which fuses its multiply-add)
    # over whole groups and against torch.lerp over some rows, for weights below
    # 0.5 and at or above it (torch's other formula), the hard copy included.
    from agents.kernels import polyak_rows

    rng = np.random.default_rng(agents)
    target = torch.from_numpy(rng.standard_normal((agents, params), dtype=np.float32) * 30)
    online = torch.from_numpy(rng.standard_normal((agents, params), dtype=np.float32))
    for taus in ([1e-3, 5e-3, 0.3, 0.5, 0.7], [1.0, 1e-3, 0.05, 0.49, 0.999]):
        tau = np.array(taus[:agents], dtype=np.float32)
        expected = target.clone()
        expected.lerp_(online, torch.from_numpy(tau[:, None]))
        mine = target.numpy().copy()
        polyak_rows(mine, online.numpy(), np.arange(agents), tau)
        assert mine.tobytes() == expected.numpy().tobytes()
        some = np.arange(0, agents, 2)
        index = torch.as_tensor(some)
        expected = target.clone()
        expected[index] = torch.lerp(
            target[index], online[index], torch.from_numpy(tau[some, None])
        )
        mine = target.numpy().copy()
        polyak_rows(mine, online.numpy(), some, tau)
        assert mine.tobytes() == expected.numpy().tobytes()


def _adam(net: StackedMLP, initial: torch.Tensor, lrs: list[float]) -> StackedAdam:
    params = initial.clone()
    return StackedAdam(params, torch.zeros_like(params), lrs)


def _mse_gradient(net: StackedMLP, optimizer: StackedAdam, x: np.ndarray, y: np.ndarray) -> None:
    """Gradient of mean((net(x) - y)^2) per agent into the optimizer's ``grad``."""
    params, grad = optimizer.params.numpy(), optimizer.grad.numpy()
    layers = net.views(params)
    outputs = net.activations(layers, x)
    upstream = 2.0 * (outputs[-1] - y) / (y.shape[1] * y.shape[2])
    net.backward(layers, outputs, upstream.astype(np.float32), net.views(grad))


def test_stacked_adam_matches_torch_adam_per_agent_learning_rate():
    net = StackedMLP([3, 5, 2])
    initial = net.init([torch.Generator().manual_seed(s) for s in (3, 4)])
    lrs = [1e-2, 3e-3]
    optimizer = _adam(net, initial, lrs)
    plains = [_torch_mlp(net, initial.numpy(), k) for k in range(2)]
    torch_opts = [
        torch.optim.Adam(m.parameters(), lr=lr) for m, lr in zip(plains, lrs, strict=True)
    ]
    generator = torch.Generator().manual_seed(0)
    for _ in range(5):
        x = torch.randn(2, 7, 3, generator=generator)
        y = torch.randn(2, 7, 2, generator=generator)
        _mse_gradient(net, optimizer, x.numpy(), y.numpy())
        optimizer.step()
        for k, (model, opt) in enumerate(zip(plains, torch_opts, strict=True)):
            opt.zero_grad()
            ((model(x[k]) - y[k]) ** 2).mean().backward()
            opt.step()
    for k, model in enumerate(plains):
        expected = net.load_state_dict(model.state_dict())[0]
        assert torch.allclose(optimizer.params[k], expected, atol=1e-6)


def test_stacked_adam_leaves_inactive_agents_untouched():
    net = StackedMLP([3, 4, 2])
    optimizer = _adam(net, net.init([torch.Generator().manual_seed(s) for s in (1, 2)]), [0.1] * 2)
    before = optimizer.params.clone()
    rng = np.random.default_rng(2)
    x, y = rng.standard_normal((2, 4, 3), np.float32), rng.standard_normal((2, 4, 2), np.float32)
    _mse_gradient(net, optimizer, x, y)
    optimizer.step(np.array([True, False]))
    assert not torch.equal(optimizer.params[0], before[0])
    assert torch.equal(optimizer.params[1], before[1])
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
    env = EnvSpec("AlternatingTest-v0")
    learner = DQNLearner(env)
    population = Population(learner, env)
    member = population.admit(config, 0, Budget(max_episodes=6))
    # Look at the ring just before the member leaves (leaving frees it).
    release = learner.release
    kept = {}

    def keep_ring(members):
        kept["ring"] = learner.replay.member(member).copy()
        release(members)

    learner.release = keep_ring
    result = population.run()[member]
    assert result.scores.tolist() == [3.0, 5.0, 3.0, 5.0, 3.0, 5.0]
    ring = kept["ring"]
    terminated = ring.column("terminated")[: ring.size].tolist()
    # Only the last transition of each terminating episode is terminal; the
    # truncated ones bootstrap (stored as non-terminal).
    assert terminated == [0, 0, 1, 0, 0, 0, 0, 0] * 3


def test_adam_compiles_where_numba_has_nowhere_to_cache_it(monkeypatch):
    """A read-only install with a read-only home: numba refuses to cache; Adam
    is compiled in the process instead, and moves the same."""
    import importlib

    import numba.core.caching

    import agents.kernels

    def nowhere(self, py_func):
        raise RuntimeError("cannot cache function: no locator available")

    monkeypatch.setattr(numba.core.caching.FunctionCache, "__init__", nowhere)
    uncached = importlib.reload(agents.kernels).adam_rows
    monkeypatch.undo()
    cached = importlib.reload(agents.kernels).adam_rows
    assert type(uncached._cache).__name__ == "NullCache"
    assert type(cached._cache).__name__ == "FunctionCache"
    rng = np.random.default_rng(0)
    arrays = [rng.standard_normal((2, 5)).astype(np.float32) for _ in range(2)]
    results = []
    for adam_rows in (uncached, cached):
        params, grad = (a.copy() for a in arrays)
        moments = [np.zeros_like(params), np.zeros_like(params)]
        adam_rows(params, grad, *moments, np.array([1]), np.float32([0.01]),
                          np.float32([0.5]), np.float32(0.1), np.float32(0.999),
                          np.float32(0.001), np.float32(1e-8))  # fmt: skip
        results.append(params)
    assert np.array_equal(results[0], results[1])
    assert np.array_equal(results[0][0], arrays[0][0])  # row 0 was not due
    assert not np.array_equal(results[0][1], arrays[0][1])


class Watcher:
    """A reporter that notes whether denormals were flushed while the run trained
    (and with ``fail``, raises at its first report, as Ctrl-C in a notebook would)."""

    def __init__(self, fail: bool) -> None:
        self.seen: set[bool] = set()
        self.fail = fail

    def report(self, value: float, episodes: int, steps: int) -> None:
        self.seen.add(flushing_denormals())
        if self.fail:
            raise KeyboardInterrupt

    def should_stop(self) -> bool:
        return False


@pytest.mark.parametrize("fail", [False, True], ids=["to its end", "raising"])
@pytest.mark.parametrize("before", [False, True], ids=["not flushing", "flushing"])
def test_training_dqn_flushes_denormals_and_puts_the_mode_back(before, fail):
    """A notebook that trains DQN (or runs a sweep's trial in-process) keeps its own
    floating-point mode: denormals are flushed while the learner has members
    (docs/PERFORMANCE.md), then the thread's mode is what it was."""
    config = make_config("dqn", {"learning_starts": 32, "buffer_size": 500,
                                 "hidden_size": 16, "batch_size": 16})  # fmt: skip
    torch.set_flush_denormal(before)
    try:
        watcher = Watcher(fail)
        with pytest.raises(KeyboardInterrupt) if fail else contextlib.nullcontext():
            train(config, EnvSpec("CartPole-v1"), 0, Budget(max_steps=200), watcher)
        assert watcher.seen == {True}
        assert flushing_denormals() is before
    finally:
        torch.set_flush_denormal(False)
