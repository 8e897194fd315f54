"""Q-networks for a population of agents, stacked along a leading dimension.

All parameters of K independent MLPs live in one ``[K, P]`` tensor. A forward
pass is one batched matmul per layer for the whole population, and an Adam
step is a handful of elementwise ops on that one tensor, whatever the depth.
A single run is simply a population of one.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence

import numpy as np
import torch

Layers = list[tuple[torch.Tensor, torch.Tensor]]

# With K > 1 the per-agent views are strided, so autograd notes that their
# gradients (views too, by design: see TrainableParams) break its preferred
# layout. Accumulation is still exact and in place; only the note is silenced.
warnings.filterwarnings("ignore", message="grad and param do not obey the gradient layout")


class StackedMLP:
    """The shape of K identical-architecture ReLU MLPs over one flat parameter tensor.

    >>> net = StackedMLP([8, 64, 64, 4])
    >>> params = net.init([torch.Generator().manual_seed(0)])
    >>> net.forward(params, torch.zeros(1, 5, 8)).shape
    torch.Size([1, 5, 4])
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

    def init(self, generators: Sequence[torch.Generator], device: str = "cpu") -> torch.Tensor:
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
        return torch.stack(rows).to(device)

    def views(self, params: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per-layer ``(weight [K, in, out], bias [K, 1, out])`` views of ``params``."""
        agents = params.shape[0]
        return [
            (
                params[:, w_off:b_off].view(agents, fan_in, fan_out),
                params[:, b_off : b_off + fan_out].view(agents, 1, fan_out),
            )
            for w_off, b_off, fan_in, fan_out in self.layers
        ]

    def forward(self, params: torch.Tensor | Layers, x: torch.Tensor) -> torch.Tensor:
        """Q-values ``[K, N, actions]`` for inputs ``x`` of shape ``[K, N, obs_dim]``.

        ``params`` is a flat ``[K, P]`` tensor or its per-layer views."""
        layers = self.views(params) if isinstance(params, torch.Tensor) else params
        h = x
        last = len(layers) - 1
        for i, (weight, bias) in enumerate(layers):
            h = torch.baddbmm(bias, h, weight)
            if i != last:
                h = torch.relu(h)
        return h

    def forward_numpy(self, params: np.ndarray, x: np.ndarray) -> np.ndarray:
        """:meth:`forward` in numpy, for acting: at batch 1 it is several times faster
        than torch's per-op overhead. ``params`` may be a view of the torch tensor."""
        agents = params.shape[0]
        h = x
        last = len(self.layers) - 1
        for i, (w_off, b_off, fan_in, fan_out) in enumerate(self.layers):
            weight = params[:, w_off:b_off].reshape(agents, fan_in, fan_out)
            h = np.matmul(h, weight)
            h += params[:, None, b_off : b_off + fan_out]
            if i != last:
                np.maximum(h, 0.0, out=h)
        return h

    def state_dict(self, params: torch.Tensor, agent: int) -> dict[str, torch.Tensor]:
        """Agent ``agent``'s weights in ``torch.nn.Sequential(Linear, ReLU, ...)`` layout,
        so they load into a plain PyTorch MLP."""
        state = {}
        row = params[agent].detach().cpu()
        for i, (w_off, b_off, fan_in, fan_out) in enumerate(self.layers):
            state[f"{2 * i}.weight"] = row[w_off:b_off].view(fan_in, fan_out).t().contiguous()
            state[f"{2 * i}.bias"] = row[b_off : b_off + fan_out].clone()
        return state

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> torch.Tensor:
        """``[1, P]`` parameters from a ``state_dict`` written by :meth:`state_dict`."""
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


class TrainableParams:
    """A flat ``[K, P]`` parameter tensor whose gradient also lands in one flat tensor.

    Autograd sees per-layer leaf views of ``flat``; each leaf's ``.grad`` is a
    view of ``grad``, so backward accumulates every layer's gradient straight
    into ``grad``. That is cheaper than differentiating through slices of one
    leaf (no full-size zero tensor per slice), and keeps Adam a few ops on one
    tensor.
    """

    def __init__(self, net: StackedMLP, initial: torch.Tensor) -> None:
        self.flat = initial.detach().clone()
        self.grad = torch.zeros_like(self.flat)
        self.layers: Layers = []
        for (weight, bias), (weight_grad, bias_grad) in zip(
            net.views(self.flat), net.views(self.grad), strict=True
        ):
            weight.requires_grad_(True).grad = weight_grad
            bias.requires_grad_(True).grad = bias_grad
            self.layers.append((weight, bias))

    def rows(self, index: torch.Tensor | None) -> Layers:
        """The layers of the agents in ``index`` (all when None); gradients flow back."""
        if index is None:
            return self.layers
        return [(weight[index], bias[index]) for weight, bias in self.layers]

    def zero_grad(self) -> None:
        self.grad.zero_()


class StackedAdam:
    """Adam over a ``[K, P]`` parameter tensor with a learning rate per agent.

    Only the agents in ``active`` move (their moments and step counts too),
    so agents that are not due for an update are untouched. The arithmetic is
    ``torch.optim.Adam``'s; the per-agent bias corrections are computed in
    numpy, which keeps a step to eight tensor ops whatever K is.
    """

    def __init__(
        self,
        params: TrainableParams,
        lr: Sequence[float],
        betas: tuple[float, float] = (0.9, 0.999),
        eps: float = 1e-8,
    ) -> None:
        self.params = params.flat
        self.grad = params.grad
        self.lr = np.asarray(lr, dtype=np.float64)
        self.beta1, self.beta2 = betas
        self.eps = eps
        self.exp_avg = torch.zeros_like(self.params)
        self.exp_avg_sq = torch.zeros_like(self.params)
        self.steps = np.zeros(len(self.lr), dtype=np.int64)

    def keep(self, rows: np.ndarray, params: TrainableParams) -> StackedAdam:
        """This optimizer's state for the agents in ``rows`` only, now driving ``params``
        (the same agents' parameters, already cut down)."""
        kept = StackedAdam(params, self.lr[rows], (self.beta1, self.beta2), self.eps)
        index = torch.as_tensor(rows, device=self.params.device)
        kept.exp_avg = self.exp_avg[index]
        kept.exp_avg_sq = self.exp_avg_sq[index]
        kept.steps = self.steps[rows]
        return kept

    def _column(self, values: np.ndarray) -> torch.Tensor:
        column = torch.from_numpy(values.astype(np.float32)[:, None])
        return column if self.params.device.type == "cpu" else column.to(self.params.device)

    @torch.no_grad()
    def step(self, active: np.ndarray | None = None) -> None:
        """One Adam update for the agents where ``active`` (bool ``[K]``) is true; all if None."""
        grad = self.grad
        if active is None:
            self.steps += 1
            self.exp_avg.lerp_(grad, 1 - self.beta1)
            self.exp_avg_sq.mul_(self.beta2).addcmul_(grad, grad, value=1 - self.beta2)
        else:
            self.steps += active
            mask = self._column(active)
            self.exp_avg.add_(mask * (1 - self.beta1) * (grad - self.exp_avg))
            self.exp_avg_sq.add_(mask * (1 - self.beta2) * (grad * grad - self.exp_avg_sq))
        steps = np.maximum(self.steps, 1)
        step_size = self.lr / (1 - self.beta1**steps)
        if active is not None:
            step_size = step_size * active
        bias2_sqrt = np.sqrt(1 - self.beta2**steps)
        denom = self.exp_avg_sq.sqrt().div_(self._column(bias2_sqrt)).add_(self.eps)
        self.params.addcdiv_(self.exp_avg * self._column(step_size), denom, value=-1.0)
