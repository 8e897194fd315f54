"""Compiled loops for the few steps where numpy's one-pass-per-op costs most.

Imported on first use (compiling, or loading numba's on-disk cache, takes a
moment), so commands that never train do not pay for numba's import.
"""

from __future__ import annotations

import numba
import numpy as np

# error_model="numpy": a float division by zero gives inf, as in numpy, instead
# of a check per element that raises; without it the loop is not vectorised
# (3.4x slower at hidden 128).
COMPILE = {"nogil": True, "error_model": "numpy"}


def compiled(function):
    """``function`` compiled, its machine code kept on disk where numba finds a
    writable place (beside this file, or the user's cache folder), so a worker
    loads it instead of compiling; compiled afresh in each process (about a
    second) where there is none, a read-only install with a read-only home."""
    try:
        return numba.njit(cache=True, **COMPILE)(function)
    except RuntimeError:  # numba's "cannot cache function ...: no locator available"
        return numba.njit(**COMPILE)(function)


@compiled
def _adam_row(params, grad, exp_avg, exp_avg_sq, step_size, bias2_sqrt, weight1, beta2, weight2,
              eps) -> None:  # fmt: skip
    for j in range(params.size):
        g = grad[j]
        m = exp_avg[j] + weight1 * (g - exp_avg[j])
        v = beta2 * exp_avg_sq[j] + weight2 * g * g
        exp_avg[j] = m
        exp_avg_sq[j] = v
        params[j] -= (m * step_size) / (np.sqrt(v) / bias2_sqrt + eps)


@compiled
def adam_rows(params: np.ndarray, grad: np.ndarray, exp_avg: np.ndarray,
              exp_avg_sq: np.ndarray, rows: np.ndarray, step_size: np.ndarray,
              bias2_sqrt: np.ndarray, weight1: np.float32, beta2: np.float32,
              weight2: np.float32, eps: np.float32) -> None:  # fmt: skip
    """One Adam step, in place, of the rows ``rows`` of the ``[K, P]`` float32 arrays.

    Row ``rows[i]`` moves by its own ``step_size[i]`` (lr over the first bias
    correction) and ``bias2_sqrt[i]`` (the square root of the second), in one
    pass over its four arrays, element by element in float32 with
    ``torch.optim.Adam``'s formula (``weight1`` is 1 - beta1 and ``weight2``
    1 - beta2, rounded to float32 from double as torch's scalars are):

        m <- m + weight1 (g - m)
        v <- beta2 v + weight2 g g
        p <- p - (m step_size) / (sqrt(v) / bias2_sqrt + eps)

    No element depends on another row, so a row's result is the same whatever
    else is in the arrays (each agent trains as if alone); the vector lanes
    compute exactly what a scalar loop would (no fast-math)."""
    for i in range(rows.size):
        k = rows[i]
        _adam_row(params[k], grad[k], exp_avg[k], exp_avg_sq[k], step_size[i], bias2_sqrt[i],
                  weight1, beta2, weight2, eps)  # fmt: skip


@compiled
def td_errors(q: np.ndarray, actions: np.ndarray, rewards: np.ndarray, terminated: np.ndarray,
              next_value: np.ndarray, gamma: np.ndarray, huber: np.ndarray, error: np.ndarray,
              grad_q: np.ndarray) -> None:  # fmt: skip
    """The TD errors of a batch and the loss's gradient with respect to the Q-values.

    For agent k and draw b, with ``a = actions[k, b]`` (stored as float32):

        target       = r + gamma_k (1 - terminated) V(s')     (no bootstrap past a true end)
        error[k, b]  = q[k, b, a] - target
        grad_q[k, b] = 0 but at a: 2 error / B (squared error), or
                       clip(error, -1, 1) / B where ``huber[k]`` (smooth L1, beta 1)

    ``q`` is ``[K, B, actions]``; every entry of ``grad_q`` (same shape) is
    written. Each operation is float32 and in the order numpy evaluates
    ``rewards + gamma * (1.0 - terminated) * next_value`` (no fused
    multiply-add: no fast-math), so the result is numpy's, bit for bit, in one
    pass instead of a dozen whole-array operations."""
    agents, batch, n_actions = q.shape
    one = np.float32(1.0)
    mse_scale, huber_scale = np.float32(2.0 / batch), np.float32(1.0 / batch)
    for k in range(agents):
        g = gamma[k]
        for b in range(batch):
            a = int(actions[k, b])
            target = rewards[k, b] + g * (one - terminated[k, b]) * next_value[k, b]
            e = q[k, b, a] - target
            error[k, b] = e
            for j in range(n_actions):
                grad_q[k, b, j] = 0.0
            if huber[k]:
                grad_q[k, b, a] = np.minimum(np.maximum(e, -one), one) * huber_scale
            else:
                grad_q[k, b, a] = e * mse_scale


@compiled
def add_bias(h: np.ndarray, bias: np.ndarray, relu: bool) -> None:
    """``h += bias``, then ``h = max(h, 0)`` where ``relu``, in one pass over ``h [K, N, out]``
    (``bias`` is ``[K, 1, out]``): numpy's ``h += bias; np.maximum(h, 0.0, out=h)``
    element for element (a NaN stays NaN), where numpy reads and writes ``h``
    twice. A sum of exactly -0.0 stays -0.0 where numpy's vector lanes may give
    +0.0; neither the next matmul nor the ReLU's gradient can tell them apart."""
    agents, rows, width = h.shape
    zero = np.float32(0.0)
    for k in range(agents):
        b = np.ascontiguousarray(bias[k, 0])  # a row of the [K, P] parameters: unit stride
        for n in range(rows):
            out = h[k, n]
            if relu:
                for j in range(width):
                    value = out[j] + b[j]
                    out[j] = zero if value < zero else value
            else:
                for j in range(width):
                    out[j] += b[j]


@compiled
def relu_backward(grad: np.ndarray, activation: np.ndarray) -> None:
    """``grad *= activation > 0`` in place, in one pass and without the mask array:
    through a ReLU, the gradient passes where its output was positive and is
    multiplied by zero elsewhere (so an inf or NaN there stays NaN, as numpy's)."""
    agents, rows, width = grad.shape
    zero = np.float32(0.0)
    for k in range(agents):
        for n in range(rows):
            g, a = grad[k, n], activation[k, n]
            for j in range(width):
                if not a[j] > zero:
                    g[j] = g[j] * zero


@compiled
def sum_over_batch(grad: np.ndarray, out: np.ndarray) -> None:
    """``out[k, 0] = grad[k, 0] + grad[k, 1] + ...`` over ``grad [K, N, width]``, in that
    order: numpy's ``np.sum(grad, axis=1, keepdims=True, out=out)`` (``out`` is
    ``[K, 1, width]``, a bias gradient's view) adds the rows one after another
    too, so the sums are its own, bit for bit, without its per-call cost."""
    agents, rows, width = grad.shape
    for k in range(agents):
        total = grad[k, 0].copy()
        for n in range(1, rows):
            row = grad[k, n]
            for j in range(width):
                total[j] += row[j]
        out[k, 0] = total


@compiled
def max_over_actions(q: np.ndarray) -> np.ndarray:
    """``q.max(-1)`` of ``q [K, B, actions]`` in one pass, without the cost of numpy's
    reduction machinery over an axis of four (21 against 1.5 us at ``[4, 128, 4]``).

    A NaN in a row gives NaN, as numpy's max. Where a row's largest value is a
    zero of both signs, the first is taken, while numpy's vector lanes may pick
    either; no TD target changes by it (``r + gamma (1 - terminated) V`` is the
    same float for V = +0 and -0 but for r = -0, and then only in a zero's
    sign again)."""
    agents, batch, n_actions = q.shape
    best = np.empty((agents, batch), dtype=q.dtype)
    for k in range(agents):
        for b in range(batch):
            value = q[k, b, 0]
            for j in range(1, n_actions):
                if q[k, b, j] > value or np.isnan(q[k, b, j]):
                    value = q[k, b, j]
                    if np.isnan(value):
                        break
            best[k, b] = value
    return best
