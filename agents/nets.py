"""Q-networks for a population of agents, stacked along a leading dimension.

All parameters of K independent MLPs live in one ``[K, P]`` float32 array.
A forward pass is one batched matmul per layer for the whole population; the
backward pass is written out by hand (three matmul-sized ops per layer), and
an Adam step is one pass over that one array, whatever the depth. A single
run is simply a population of one.

Forward and backward run in numpy: at these sizes (hidden 32-128, batches of
32-128, a few agents per shape) the per-op cost of PyTorch's eager CPU
kernels and its autograd bookkeeping dominate the arithmetic, and numpy's
matmul is as fast or faster (docs/PERFORMANCE.md). torch draws the initial
weights (``torch.nn.Linear``'s distribution, per-agent generators), runs the
target update on views of the same memory, and stores ``weights.pt``. Between
the matmuls, the bias and ReLU of each layer, the ReLU's gradient and the bias
gradient are each one compiled pass, as is Adam over the whole memory
(``agents.kernels``), each numpy's arithmetic bit for bit but Adam's. Training
runs a shape group's whole gradient step, and its greedy acting, as one
compiled pass each (``agents.kernels.learn_group``, ``greedy_actions``); the
passes here are what those are held to, bit for bit, and what evaluation runs.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import numpy as np
import torch

Layers = list[tuple[np.ndarray, np.ndarray]]  # per layer: weight [K, in, out], bias [K, 1, out]


class StackedMLP:
    """The shape of K identical-architecture ReLU MLPs over one flat parameter array.

    >>> net = StackedMLP([8, 64, 64, 4])
    >>> params = net.init([torch.Generator().manual_seed(0)]).numpy()
    >>> net.forward(params, np.zeros((1, 5, 8), dtype=np.float32)).shape
    (1, 5, 4)
    """

    def __init__(self, sizes: Sequence[int]) -> None:
        if len(sizes) < 2 or any(s <= 0 for s in sizes):
            raise ValueError(f"layer sizes must be positive and at least two, got {sizes}")
        self.sizes = tuple(int(s) for s in sizes)
        self.layers: list[tuple[int, int, int, int]] = []  # (weight offset, bias offset, in, out)
        offset = 0
        for fan_in, fan_out in zip(self.sizes[:-1], self.sizes[1:], strict=True):
            self.layers.append((offset, offset + fan_in * fan_out, fan_in, fan_out))
            offset += fan_in * fan_out + fan_out
        self.num_params = offset
        self.table = np.array(self.layers, dtype=np.int64)  # the layers, for compiled passes

    def init(self, generators: Sequence[torch.Generator]) -> torch.Tensor:
        """Fresh ``[K, P]`` parameters, agent k drawn from ``generators[k]``.

        Same distribution as ``torch.nn.Linear``'s default: weights and biases
        uniform in +-1/sqrt(fan_in).
        """
        rows = []
        for generator in generators:
            row = torch.empty(self.num_params)
            for w_off, b_off, fan_in, fan_out in self.layers:
                bound = 1.0 / math.sqrt(fan_in)
                row[w_off:b_off].uniform_(-bound, bound, generator=generator)
                row[b_off : b_off + fan_out].uniform_(-bound, bound, generator=generator)
            rows.append(row)
        return torch.stack(rows)

    def views(self, params: np.ndarray) -> Layers:
        """Per-layer ``(weight [K, in, out], bias [K, 1, out])`` views of a ``[K, P]`` array:
        writing into them writes into ``params``."""
        agents = params.shape[0]
        layers = []
        for w_off, b_off, fan_in, fan_out in self.layers:
            weight = params[:, w_off:b_off].reshape(agents, fan_in, fan_out)
            assert weight.base is not None, "a reshape that copies would not write through"
            layers.append((weight, params[:, None, b_off : b_off + fan_out]))
        return layers

    @staticmethod
    def activations(layers: Layers, x: np.ndarray) -> list[np.ndarray]:
        """Every layer's output for inputs ``x [K, N, in]``: ``[x, h1, ..., q]``,
        hidden outputs after their ReLU; the last is the Q-values ``[K, N, actions]``."""
        from agents.kernels import add_bias

        outputs = [x]
        last = len(layers) - 1
        for i, (weight, bias) in enumerate(layers):
            h = np.matmul(outputs[-1], weight)
            add_bias(h, bias, i != last)  # and the ReLU of a hidden layer
            outputs.append(h)
        return outputs

    def forward(self, params: np.ndarray | Layers, x: np.ndarray) -> np.ndarray:
        """Q-values ``[K, N, actions]`` for ``x [K, N, obs_dim]``; ``params`` is a
        ``[K, P]`` array or its :meth:`views`."""
        layers = self.views(params) if isinstance(params, np.ndarray) else params
        return self.activations(layers, x)[-1]

    @staticmethod
    def backward(
        layers: Layers, outputs: Sequence[np.ndarray], grad_q: np.ndarray, grads: Layers
    ) -> None:
        """Gradients of a loss with ``d loss / d q = grad_q`` into ``grads`` (the
        :meth:`views` of a ``[K, P]`` gradient array), given :meth:`activations`'s
        ``outputs`` of the same forward pass. Every gradient entry is overwritten."""
        from agents.kernels import relu_backward, sum_over_batch

        g = grad_q
        for i in range(len(layers) - 1, -1, -1):
            weight_grad, bias_grad = grads[i]
            np.matmul(outputs[i].swapaxes(1, 2), g, out=weight_grad)
            sum_over_batch(g, bias_grad)
            if i:
                g = np.matmul(g, layers[i][0].swapaxes(1, 2))
                relu_backward(g, outputs[i])  # through the ReLU of layer i - 1

    def state_dict(self, params: np.ndarray | torch.Tensor, agent: int) -> dict[str, torch.Tensor]:
        """Agent ``agent``'s weights in ``torch.nn.Sequential(Linear, ReLU, ...)`` layout,
        so they load into a plain PyTorch MLP."""
        state = {}
        row = torch.as_tensor(params[agent]).detach().clone()
        for i, (w_off, b_off, fan_in, fan_out) in enumerate(self.layers):
            state[f"{2 * i}.weight"] = row[w_off:b_off].view(fan_in, fan_out).t().contiguous()
            state[f"{2 * i}.bias"] = row[b_off : b_off + fan_out].clone()
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[1, P]`` parameters from a ``state_dict`` written by :meth:`state_dict`.

        ValueError, naming the tensors or the layer, when ``state`` (a file's, so
        anything) is not exactly this network's."""
        expected = [
            f"{2 * i}.{part}" for i in range(len(self.layers)) for part in ("weight", "bias")
        ]
        missing = [name for name in expected if name not in state]
        unexpected = sorted(set(state) - set(expected))
        if missing or unexpected:
            wrong = [
                f"{what} {', '.join(names)}"
                for what, names in (("no", missing), ("unexpected", unexpected))
                if names
            ]
            raise ValueError(f"not the tensors of a {'->'.join(map(str, self.sizes))} "
                             f"network: {'; '.join(wrong)}")  # fmt: skip
        row = torch.empty(self.num_params)
        for i, (w_off, b_off, fan_in, fan_out) in enumerate(self.layers):
            weight, bias = state[f"{2 * i}.weight"], state[f"{2 * i}.bias"]
            if tuple(weight.shape) != (fan_out, fan_in) or tuple(bias.shape) != (fan_out,):
                raise ValueError(
                    f"layer {i}: weights of shape {tuple(weight.shape)} do not fit a "
                    f"{fan_in}->{fan_out} layer"
                )
            row[w_off:b_off] = weight.t().reshape(-1)
            row[b_off : b_off + fan_out] = bias
        return row.unsqueeze(0)


@functools.cache
def bias_corrections(beta: float) -> np.ndarray:
    """``1 - beta ** step`` for ``step`` = 0, 1, ... as numpy computes it (float64), up
    to the first step at which ``beta ** step`` is below 2**-60: from there on the
    formula gives 1.0 exactly (it rounds to 1.0 below 2**-54), so the last entry
    stands for every later step (``tests/test_dqn_math.py`` holds the table to the
    formula over millions of steps).

    A table, so that compiled code (``agents.kernels.learn_group``) takes numpy's
    own values: numpy's ``power`` is not libm's ``pow`` everywhere (on a Zen 5
    core, 37,437 of the first 2M powers of 0.999 differ from the ``pow`` numba
    calls in the last bit), and a compiled ``pow`` would move an Adam step by a
    bit now and then."""
    if not 0.0 <= beta < 1.0:
        raise ValueError(f"Adam's beta: expected a number in [0, 1), got {beta!r}")
    last = 1 if beta == 0.0 else math.ceil(-60 * math.log(2) / math.log(beta))
    table = 1 - beta ** np.arange(last + 1, dtype=np.int64)
    table.setflags(write=False)
    return table


class StackedAdam:
    """Adam over a ``[K, P]`` parameter tensor with a learning rate per agent.

    ``params`` and ``grad`` are torch tensors (usually sharing memory with the
    numpy arrays the forward and backward passes use), contiguous float32.
    Only the agents in ``active`` move (their moments and step counts too), so
    agents that are not due for an update are untouched. The arithmetic is
    ``torch.optim.Adam``'s, in one compiled pass over the arrays (eight torch
    ops over the whole ``[K, P]`` arrays cost a quarter of all learning time in
    a profile, issue 20); the per-agent bias corrections come from numpy's
    (:func:`bias_corrections`).
    """

    def __init__(
        self,
        params: torch.Tensor,
        grad: torch.Tensor,
        lr: Sequence[float],
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.params, self.grad = params, grad
        self.lr = np.asarray(lr, dtype=np.float64)
        self.beta1, self.beta2 = betas
        self.eps = eps
        self.exp_avg = torch.zeros_like(self.params)
        self.exp_avg_sq = torch.zeros_like(self.params)
        self.steps = np.zeros(len(self.lr), dtype=np.int64)
        self._scalars: tuple[np.float32, np.float32, np.float32, np.float32] | None = None

    def keep(self, rows: np.ndarray, params: torch.Tensor, grad: torch.Tensor) -> StackedAdam:
        """This optimizer's state for the agents in ``rows`` only, now driving ``params``
        and ``grad`` (the same agents', already cut down)."""
        kept = StackedAdam(params, grad, self.lr[rows], (self.beta1, self.beta2), self.eps)
        index = torch.as_tensor(rows)
        kept.exp_avg = self.exp_avg[index]
        kept.exp_avg_sq = self.exp_avg_sq[index]
        kept.steps = self.steps[rows]
        return kept

    def append(self, params: torch.Tensor, grad: torch.Tensor, lr: float, exp_avg: torch.Tensor,
               exp_avg_sq: torch.Tensor, steps: int) -> StackedAdam:  # fmt: skip
        """This optimizer's state with one more agent as the last row (its moments
        ``[1, P]`` and step count), now driving ``params`` and ``grad`` (with that row)."""
        grown = StackedAdam(params, grad, [*self.lr, lr], (self.beta1, self.beta2), self.eps)
        grown.exp_avg = torch.cat([self.exp_avg, exp_avg])
        grown.exp_avg_sq = torch.cat([self.exp_avg_sq, exp_avg_sq])
        grown.steps = np.append(self.steps, steps)
        return grown

    def advance(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Count one more step for the agents at ``rows`` and return their step sizes
        (lr over the first bias correction) and the square roots of their second
        bias corrections, float32, for :func:`agents.kernels.adam_rows`.
        ``agents.kernels.learn_group`` computes the same from the same tables."""
        self.steps[rows] += 1
        first, second = self.corrections()
        steps = self.steps[rows]
        step_size = (self.lr[rows] / first[np.minimum(steps, len(first) - 1)]).astype(np.float32)
        bias2_sqrt = np.sqrt(second[np.minimum(steps, len(second) - 1)]).astype(np.float32)
        return step_size, bias2_sqrt

    def corrections(self) -> tuple[np.ndarray, np.ndarray]:
        """The bias corrections ``1 - beta ** step`` of both moments, by step
        (:func:`bias_corrections`; the last entry stands for every later step)."""
        return bias_corrections(self.beta1), bias_corrections(self.beta2)

    def scalars(self) -> tuple[np.float32, np.float32, np.float32, np.float32]:
        """1 - beta1, beta2, 1 - beta2 and eps, rounded to float32 as torch's scalars are."""
        if self._scalars is None:  # made once: a gradient step asks for them every time
            self._scalars = (np.float32(1 - self.beta1), np.float32(self.beta2),
                             np.float32(1 - self.beta2), np.float32(self.eps))  # fmt: skip
        return self._scalars

    def step(self, active: np.ndarray | None = None) -> None:
        """One Adam update for the agents where ``active`` (bool ``[K]``) is true; all if None.

        One compiled pass per agent row (``agents.kernels.adam_rows``): the rows
        that do not move are not touched, and a row's arithmetic is the same
        whether its neighbours were due too or not.
        """
        from agents.kernels import adam_rows

        rows = np.arange(len(self.lr)) if active is None else np.flatnonzero(active)
        if rows.size == 0:
            return
        step_size, bias2_sqrt = self.advance(rows)
        adam_rows(self.params.numpy(), self.grad.numpy(), self.exp_avg.numpy(),
                  self.exp_avg_sq.numpy(), rows, step_size, bias2_sqrt,
                  *self.scalars())  # fmt: skip
