"""Compiled loops for the few steps where numpy's one-pass-per-op costs most.

Imported on first use (compiling, or loading numba's on-disk cache, takes a
moment), so commands that never train do not pay for numba's import.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic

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
    for k in range(q.shape[0]):
        _td_rows(q[k], actions[k], rewards[k], terminated[k], next_value[k], gamma[k], huber[k],
                 error[k], grad_q[k])  # fmt: skip


@compiled
def _td_rows(q, actions, rewards, terminated, next_value, gamma, huber, error, grad_q) -> None:
    """:func:`td_errors` for one agent: ``q`` and ``grad_q`` ``[B, actions]``, the rest ``[B]``."""
    batch, n_actions = q.shape
    one = np.float32(1.0)
    mse_scale, huber_scale = np.float32(2.0 / batch), np.float32(1.0 / batch)
    for b in range(batch):
        a = int(actions[b])
        target = rewards[b] + gamma * (one - terminated[b]) * next_value[b]
        e = q[b, a] - target
        error[b] = e
        for j in range(n_actions):
            grad_q[b, j] = 0.0
        if huber:
            grad_q[b, a] = np.minimum(np.maximum(e, -one), one) * huber_scale
        else:
            grad_q[b, a] = e * mse_scale


@compiled
def _bias_rows(h: np.ndarray, bias: np.ndarray, relu: bool) -> None:
    """``h += bias`` over the rows of ``h [N, out]``, then ``max(h, 0)`` where ``relu``
    (``bias`` is ``[out]``, unit stride)."""
    zero = np.float32(0.0)
    for n in range(h.shape[0]):
        out = h[n]
        if relu:
            for j in range(h.shape[1]):
                value = out[j] + bias[j]
                out[j] = zero if value < zero else value
        else:
            for j in range(h.shape[1]):
                out[j] += bias[j]


@compiled
def add_bias(h: np.ndarray, bias: np.ndarray, relu: bool) -> None:
    """``h += bias``, then ``h = max(h, 0)`` where ``relu``, in one pass over ``h [K, N, out]``
    (``bias`` is ``[K, 1, out]``): numpy's ``h += bias; np.maximum(h, 0.0, out=h)``
    element for element (a NaN stays NaN), where numpy reads and writes ``h``
    twice. A sum of exactly -0.0 stays -0.0 where numpy's vector lanes may give
    +0.0; neither the next matmul nor the ReLU's gradient can tell them apart."""
    for k in range(h.shape[0]):
        # a row of the [K, P] parameters, copied to unit stride so the loop vectorises
        _bias_rows(h[k], np.ascontiguousarray(bias[k, 0]), relu)


@compiled
def _relu_grad_rows(grad: np.ndarray, activation: np.ndarray) -> None:
    # A product by one or zero for every element, not a store only where the unit
    # was off: the branch does not vectorise and mispredicts on about half the
    # units (6x slower at [128, 128]); g * 1 is g, bit for bit, NaN included.
    zero, one = np.float32(0.0), np.float32(1.0)
    for n in range(grad.shape[0]):
        g, a = grad[n], activation[n]
        for j in range(grad.shape[1]):
            g[j] = g[j] * (one if a[j] > zero else zero)


@compiled
def relu_backward(grad: np.ndarray, activation: np.ndarray) -> None:
    """``grad *= activation > 0`` in place, in one pass and without the mask array:
    through a ReLU, the gradient passes where its output was positive and is
    multiplied by zero elsewhere (so an inf or NaN there stays NaN, as numpy's)."""
    for k in range(grad.shape[0]):
        _relu_grad_rows(grad[k], activation[k])


@compiled
def _sum_rows(grad: np.ndarray, out: np.ndarray) -> None:
    """``out = grad[0] + grad[1] + ...`` over the rows of ``grad [N, width]``, in that order."""
    total = grad[0].copy()
    for n in range(1, grad.shape[0]):
        row = grad[n]
        for j in range(grad.shape[1]):
            total[j] += row[j]
    out[:] = total


@compiled
def sum_over_batch(grad: np.ndarray, out: np.ndarray) -> None:
    """``out[k, 0] = grad[k, 0] + grad[k, 1] + ...`` over ``grad [K, N, width]``, in that
    order: numpy's ``np.sum(grad, axis=1, keepdims=True, out=out)`` (``out`` is
    ``[K, 1, width]``, a bias gradient's view) adds the rows one after another
    too, so the sums are its own, bit for bit, without its per-call cost."""
    for k in range(grad.shape[0]):
        _sum_rows(grad[k], out[k, 0])


@compiled
def max_over_actions(q: np.ndarray) -> np.ndarray:
    """``q.max(-1)`` of ``q [K, B, actions]`` in one pass, without the cost of numpy's
    reduction machinery over an axis of four (21 against 1.5 us at ``[4, 128, 4]``).

    A NaN in a row gives NaN, as numpy's max. Where a row's largest value is a
    zero of both signs, the first is taken, while numpy's vector lanes may pick
    either; no TD target changes by it (``r + gamma (1 - terminated) V`` is the
    same float for V = +0 and -0 but for r = -0, and then only in a zero's
    sign again)."""
    agents, batch = q.shape[0], q.shape[1]
    best = np.empty((agents, batch), dtype=q.dtype)
    for k in range(agents):
        for b in range(batch):
            best[k, b] = _row_max(q[k, b])
    return best


@compiled
def _row_max(values: np.ndarray):
    """The largest of ``values``, NaN if one is NaN (numpy's ``max``)."""
    value = values[0]
    for j in range(1, values.size):
        if values[j] > value or np.isnan(values[j]):
            value = values[j]
            if np.isnan(value):
                break
    return value


@compiled
def _row_argmax(values: np.ndarray) -> int:
    """The first index of the largest of ``values``, or of the first NaN (numpy's ``argmax``)."""
    best = 0
    if np.isnan(values[0]):
        return 0
    for j in range(1, values.size):
        if np.isnan(values[j]):
            return j
        if values[j] > values[best]:
            best = j
    return best


# -- whole passes: one call per shape group and tick ---------------------------------------
#
# ``layers`` is ``StackedMLP.table``: a row (weight offset, bias offset, in, out) per
# layer into a ``[K, P]`` parameter row. Each matmul is ``np.dot`` on 2-D float32
# arrays, which numba hands to the BLAS (SciPy's OpenBLAS) as numpy's matmul does
# (NumPy's OpenBLAS): the same kernel for these shapes, so the sums come out as
# numpy's, bit for bit (``tests/test_dqn_math.py`` holds them to the numpy passes in
# ``agents.nets``). One call replaces some forty numpy and compiled-pass calls of a
# gradient step (docs/PERFORMANCE.md, "A third pass"); ``learn_group`` takes in the
# replay draws, Adam's step counts and the losses too, whose Python around the
# kernel cost about 60 us a call in a tick's cold caches (docs/PERFORMANCE.md,
# "The gradient step's Python folded in").


@compiled
def _forward_row(layers: np.ndarray, params: np.ndarray, x: np.ndarray) -> list:
    """Every layer's output for one agent's parameter row and inputs ``x [N, in]``:
    ``[x, h1, ..., q]`` (``StackedMLP.activations`` for one agent)."""
    outputs = [x]
    last = layers.shape[0] - 1
    for i in range(layers.shape[0]):
        w_off, b_off, fan_in, fan_out = layers[i, 0], layers[i, 1], layers[i, 2], layers[i, 3]
        h = np.dot(outputs[i], params[w_off:b_off].reshape(fan_in, fan_out))
        _bias_rows(h, params[b_off : b_off + fan_out], i != last)
        outputs.append(h)
    return outputs


@compiled
def greedy_actions(members: np.ndarray, joined: np.ndarray, slots: np.ndarray,
                   rows: np.ndarray, groups: np.ndarray, layers: np.ndarray, obs: np.ndarray,
                   actions: np.ndarray) -> None:  # fmt: skip
    """The greedy action of each listed member for its observation, into ``actions[i]``
    (``obs [len(members), obs_dim]``, contiguous float32): ``StackedMLP.forward`` and
    argmax over the member's own parameter row, every shape group in one call.

    Member k is row ``rows[k]`` of group ``slots[k]``; ``groups[g]`` is (the address
    of group g's ``[K, P]`` float32 parameters, K, P, the first of its layers in
    ``layers``, how many), and ``layers`` the groups' ``StackedMLP.table`` one
    after another. ValueError, before any is computed, if one is not ``joined``."""
    for i in range(members.size):
        k = members[i]
        if k < 0 or k >= joined.size or not joined[k]:
            raise ValueError("greedy_actions: a member listed is not in the population")
    for i in range(members.size):
        k = members[i]
        group = groups[slots[k]]
        params = numba.carray(_float32_pointer(np.uint64(group[0])), (group[1], group[2]))
        table = layers[group[3] : group[3] + group[4]]
        q = _forward_row(table, params[rows[k]], obs[i : i + 1])[-1]
        actions[i] = _row_argmax(q[0])


@compiled
def learn_group(members, due, states, next_uint32, ring_rows, capacities, sizes, layers, online,
                target, grad, exp_avg, exp_avg_sq, batch_size, obs_dim, gamma, huber, double,
                lr, adam_steps, first, second, weight1, beta2, weight2, eps,
                losses) -> int:  # fmt: skip
    """One gradient step of DQN for the members ``due`` (ascending, each once) of a shape
    group, in place, and each one's TD loss into ``losses [len(due)]``: one call per
    group and tick.

    ``members`` are the group's member ids (its rows, in order); ``online``,
    ``target``, ``grad`` and the Adam moments are its ``[K, P]`` arrays, and
    ``gamma``, ``huber``, ``double``, ``lr`` and ``adam_steps`` its columns by row.
    ``states``, ``next_uint32``, ``ring_rows``, ``capacities`` and ``sizes`` are
    the generators and replay rings by member id (:func:`sample_rows`); ``first``
    and ``second`` Adam's bias-correction tables (``agents.nets.bias_corrections``).

    For each due member: its minibatch drawn from its ring by its generator
    (``ReplayRing.sample``); one more Adam step counted with its step size and
    bias correction (``StackedAdam.advance``); the online forward pass, the target
    network's value of the next state (Double DQN: at the online network's
    argmax), the TD errors and their gradient, the backward pass into its ``grad``
    row and the Adam step of its row (``agents.dqn._Group.reference_learn``'s numpy
    passes, in their order); and its loss as ``agents.dqn.td_losses`` gives it.
    Each member's arithmetic is that of the separate passes and owes nothing to
    the other rows.

    Returns -1; or, before anything is drawn or changed, the place in ``due`` of
    the first member that is not in the group or has no generator or no stored
    transition."""
    rows = np.searchsorted(members, due)
    for i in range(due.size):
        k = due[i]
        if (rows[i] >= members.size or members[rows[i]] != k or k >= states.size
                or k >= sizes.size or states[k] == 0 or sizes[k] == 0
                or ring_rows[k] == 0):  # fmt: skip
            return i
    batch = np.empty((due.size, batch_size, 2 * obs_dim + 3), dtype=np.float32)
    sample_rows(due, states, next_uint32, ring_rows, capacities, sizes, batch)
    error = np.empty(batch_size, dtype=np.float32)
    for i in range(due.size):
        k = rows[i]
        count = adam_steps[k] + 1
        adam_steps[k] = count
        step_size = np.float32(lr[k] / first[min(count, first.size - 1)])
        bias2_sqrt = np.float32(np.sqrt(second[min(count, second.size - 1)]))
        _learn_row(layers, online[k], target[k], grad[k], exp_avg[k], exp_avg_sq[k], batch[i],
                   obs_dim, gamma[k], huber[k], double[k], step_size, bias2_sqrt, weight1,
                   beta2, weight2, eps, error)  # fmt: skip
        losses[i] = _td_loss(error, huber[k])
    return -1


@compiled
def _learn_row(layers, online, target, grad, exp_avg, exp_avg_sq, batch, obs_dim, gamma,
               huber, double, step_size, bias2_sqrt, weight1, beta2, weight2, eps,
               error) -> None:  # fmt: skip
    """:func:`learn_group`'s gradient step for one member: its parameter rows ``[P]``,
    its minibatch ``batch [B, 2 obs_dim + 3]`` as the replay stores it (``s``,
    ``s'``, action, reward, terminated), its TD errors into ``error [B]``."""
    last = layers.shape[0] - 1
    obs = np.ascontiguousarray(batch[:, :obs_dim])
    next_obs = np.ascontiguousarray(batch[:, obs_dim : 2 * obs_dim])
    outputs = _forward_row(layers, online, obs)
    q_next = _forward_row(layers, target, next_obs)[-1]
    next_value = np.empty(q_next.shape[0], dtype=np.float32)
    if double:
        online_next = _forward_row(layers, online, next_obs)[-1]
        for b in range(q_next.shape[0]):
            next_value[b] = q_next[b, _row_argmax(online_next[b])]
    else:
        for b in range(q_next.shape[0]):
            next_value[b] = _row_max(q_next[b])
    g = np.empty_like(outputs[-1])
    stored = batch[:, 2 * obs_dim :]  # action, reward, terminated
    _td_rows(outputs[-1], stored[:, 0], stored[:, 1], stored[:, 2], next_value, gamma, huber,
             error, g)  # fmt: skip
    for j in range(last, -1, -1):
        w_off, b_off, fan_in, fan_out = layers[j, 0], layers[j, 1], layers[j, 2], layers[j, 3]
        np.dot(outputs[j].T, g, grad[w_off:b_off].reshape(fan_in, fan_out))
        _sum_rows(g, grad[b_off : b_off + fan_out])
        if j:
            g = np.dot(g, online[w_off:b_off].reshape(fan_in, fan_out).T)
            _relu_grad_rows(g, outputs[j])  # through the ReLU of layer j - 1
    _adam_row(online, grad, exp_avg, exp_avg_sq, step_size, bias2_sqrt, weight1, beta2, weight2,
              eps)  # fmt: skip


@compiled
def _td_loss(error: np.ndarray, huber: bool) -> np.float32:
    """The mean loss over TD errors ``error [B]``, as ``agents.dqn.td_losses`` computes
    it: each squared (or Huber's ``0.5 e e`` below 1 and ``|e| - 0.5`` above, in
    float32), summed in numpy's order (:func:`_pairwise_sum`), then divided by ``B``
    in float64 and rounded to float32, as numpy divides by an integer count."""
    values = np.empty_like(error)
    half = np.float32(0.5)
    for b in range(error.size):
        e = error[b]
        if huber:
            absolute = abs(e)
            values[b] = half * e * e if absolute < np.float32(1.0) else absolute - half
        else:
            values[b] = e * e
    # numpy's reduce starts from add's identity, 0: the sum is 0 + the pairwise sum
    total = np.float32(0.0) + _pairwise_sum(values, 0, values.size)
    return np.float32(np.float64(total) / values.size)


@compiled
def _pairwise_sum(values: np.ndarray, start: int, count: int) -> np.float32:
    """The float32 sum of ``values[start : start + count]`` in the order numpy's
    ``add.reduce`` adds a contiguous run: up to 128 values as :func:`_block_sum`
    does; above, the two halves (the first a multiple of 8) each so, then added
    (``tests/test_dqn_math.py`` holds it to numpy's, bit for bit). numpy's
    recursion is a loop over a stack here: numba cannot load a recursive function
    from its cache (the cached call crashes)."""
    if count <= 128:
        return _block_sum(values, start, count)
    starts, counts = np.empty(64, dtype=np.int64), np.empty(64, dtype=np.int64)
    stages, lefts = np.zeros(64, dtype=np.int64), np.empty(64, dtype=np.float32)
    starts[0], counts[0] = start, count
    top, value = 0, np.float32(0.0)
    while top >= 0:  # each frame: 0 its left half next, 1 its right, 2 their sum
        n = counts[top]
        if n <= 128:
            value = _block_sum(values, starts[top], n)
            top -= 1
            continue
        half = n // 2
        half -= half % 8
        if stages[top] == 2:
            value = lefts[top] + value
            top -= 1
            continue
        if stages[top] == 1:
            lefts[top] = value
        stages[top] += 1
        left = stages[top] == 1
        top += 1
        starts[top] = starts[top - 1] + (0 if left else half)
        counts[top] = half if left else n - half
        stages[top] = 0
    return value


@compiled
def _block_sum(values: np.ndarray, start: int, count: int) -> np.float32:
    """numpy's float32 sum of up to 128 contiguous values: one by one below 8; else
    eight running sums of every eighth value, added in pairs, then the rest one
    by one."""
    if count < 8:
        total = np.float32(0.0)
        for i in range(start, start + count):
            total += values[i]
        return total
    r = values[start : start + 8].copy()
    i = 8
    while i < count - count % 8:
        for j in range(8):
            r[j] += values[start + i + j]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for j in range(start + i, start + count):
        total += values[j]
    return total


@compiled
def count_step(members: np.ndarray, steps: np.ndarray, train_every: np.ndarray,
               target_every: np.ndarray, stored: np.ndarray,
               learn_from: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """One env step counted for each of ``members`` (ascending ids, each once), in place
    in ``steps``; returns the members due a gradient step (their count a multiple of
    their ``train_every`` and at least ``learn_from`` transitions ``stored``) and those
    due a target update (a multiple of ``target_every``), both ascending. The columns
    are indexed by member id. One call in place of the dozen numpy calls of
    ``steps[members] += 1`` and the masks, which cost about 11 us a tick at K=1."""
    due = np.empty(members.size, dtype=np.int64)
    refresh = np.empty(members.size, dtype=np.int64)
    n_due = n_refresh = 0
    for i in range(members.size):
        k = members[i]
        count = steps[k] + 1
        steps[k] = count
        if count % train_every[k] == 0 and stored[k] >= learn_from[k]:
            due[n_due] = k
            n_due += 1
        if count % target_every[k] == 0:
            refresh[n_refresh] = k
            n_refresh += 1
    return due[:n_due], refresh[:n_refresh]


@compiled
def record_losses(members: np.ndarray, losses: np.ndarray, loss_sum: np.ndarray,
                  loss_count: np.ndarray, diverged: np.ndarray) -> None:  # fmt: skip
    """Each of ``members``' gradient-step loss ``losses[i]`` counted into its episode's
    ``loss_sum`` (float64) and ``loss_count``, or, where not finite, the member marked
    ``diverged`` instead (columns by member id)."""
    for i in range(members.size):
        k = members[i]
        if np.isfinite(losses[i]):
            loss_sum[k] += np.float64(losses[i])
            loss_count[k] += 1
        else:
            diverged[k] = True


# -- draws from the members' own numpy generators, in compiled code --------------------
#
# A member's ``np.random.Generator`` is reached through its bit generator's C
# interface (numpy's documented ``BitGenerator.ctypes``: the address of its state
# and of its ``next_double`` and ``next_uint32``), so a draw here advances the very
# state the Python object holds and gives the value ``Generator.random()`` or
# ``Generator.integers`` gives (``tests/test_dqn_math.py`` and
# ``tests/test_schedules_replay.py`` hold them to numpy's, draw for draw). One
# call per tick or group in place of a Python loop over the members, where each
# ``integers`` call cost about 3 us. The addresses come from
# ``agents.replay.Generators``; the caller keeps the Generator objects, and the
# arrays whose addresses it hands over, alive and in place.


def _c_call(result, llvm_result):
    """An intrinsic ``call(function, state)``: the C function at address ``function``
    called on the state at address ``state`` (both uint64), returning ``result``."""

    @intrinsic
    def call(typingctx, function, state):
        def codegen(context, builder, signature, args):
            byte_pointer = ir.IntType(8).as_pointer()
            callee = ir.FunctionType(llvm_result, [byte_pointer]).as_pointer()
            return builder.call(builder.inttoptr(args[0], callee),
                                [builder.inttoptr(args[1], byte_pointer)])  # fmt: skip

        return result(types.uint64, types.uint64), codegen

    return call


_next_double = _c_call(types.float64, ir.DoubleType())
_next_uint32 = _c_call(types.uint32, ir.IntType(32))


@intrinsic
def _float32_pointer(typingctx, address):
    """The float32 pointer at address ``address`` (uint64), for ``numba.carray``."""

    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return types.CPointer(types.float32)(types.uint64), codegen


@compiled
def _bounded(next_uint32, state, high):
    """``Generator.integers(high)`` (int64, ``0 <= high - 1 <= 2**32 - 1``): numpy's
    Lemire draw with rejection from 32-bit words, no word drawn where ``high`` is 1."""
    span = np.uint64(high - 1)
    if span == 0:
        return 0
    if span == np.uint64(0xFFFFFFFF):
        return np.int64(_next_uint32(next_uint32, state))
    excl = span + np.uint64(1)
    low32 = np.uint64(0xFFFFFFFF)
    m = np.uint64(_next_uint32(next_uint32, state)) * excl
    leftover = m & low32
    if leftover < excl:
        threshold = (low32 - span) % excl
        while leftover < threshold:
            m = np.uint64(_next_uint32(next_uint32, state)) * excl
            leftover = m & low32
    return np.int64(m >> np.uint64(32))


@compiled
def explore(members: np.ndarray, states: np.ndarray, next_double: np.ndarray,
            next_uint32: np.ndarray, epsilon: np.ndarray, n_actions: int,
            actions: np.ndarray) -> None:  # fmt: skip
    """Epsilon-greedy, in place: for member k = ``members[i]``, a uniform draw from its
    generator and, where it falls below ``epsilon[k]``, ``actions[i]`` replaced by a
    uniform action from the same generator (``if rng.random() < eps: a =
    rng.integers(n_actions)``). The other arrays are indexed by member id."""
    for i in range(members.size):
        k = members[i]
        if _next_double(next_double[k], states[k]) < epsilon[k]:
            actions[i] = _bounded(next_uint32[k], states[k], n_actions)


@compiled
def sample_rows(agents: np.ndarray, states: np.ndarray, next_uint32: np.ndarray,
                ring_rows: np.ndarray, capacities: np.ndarray, sizes: np.ndarray,
                out: np.ndarray) -> None:  # fmt: skip
    """For each listed agent k (row i of ``out [len(agents), B, width]``), ``B`` uniform
    draws with replacement from its ``sizes[k]`` stored rows, by its own generator:
    ``np.take(rows, rng.integers(0, size, size=B), axis=0, out=out[i])``. Agent k's
    ring is ``capacities[k]`` rows of ``width`` float32 at address ``ring_rows[k]``;
    ``states`` and ``next_uint32`` are indexed by agent too."""
    batch, width = out.shape[1], out.shape[2]
    for i in range(agents.size):
        k = agents[i]
        rows = numba.carray(_float32_pointer(ring_rows[k]), (capacities[k], width))
        target = out[i]
        for b in range(batch):
            target[b] = rows[_bounded(next_uint32[k], states[k], sizes[k])]


@compiled
def add_rows(agents: np.ndarray, obs: np.ndarray, actions: np.ndarray, rewards: np.ndarray,
             next_obs: np.ndarray, terminated: np.ndarray, ring_rows: np.ndarray,
             capacities: np.ndarray, positions: np.ndarray, sizes: np.ndarray) -> None:  # fmt: skip
    """One transition stored for each listed agent k (row i of the float32 inputs):
    ``(s, s', a, r, terminated)`` written at ``positions[k]`` of its ring (laid out
    as in :func:`sample_rows`), which then moves on by one, back to 0 at
    ``capacities[k]``; ``sizes[k]`` grows up to the capacity."""
    d = obs.shape[1]
    for i in range(agents.size):
        k = agents[i]
        if k < 0 or k >= ring_rows.size or ring_rows[k] == 0:
            raise ValueError("add_rows: an agent listed has no ring")
    for i in range(agents.size):
        k = agents[i]
        capacity = capacities[k]
        ring = numba.carray(_float32_pointer(ring_rows[k]), (capacity, 2 * d + 3))
        row = ring[positions[k]]
        row[:d] = obs[i]
        row[d : 2 * d] = next_obs[i]
        row[2 * d], row[2 * d + 1], row[2 * d + 2] = actions[i], rewards[i], terminated[i]
        positions[k] = (positions[k] + 1) % capacity
        sizes[k] = min(sizes[k] + 1, capacity)


@intrinsic
def _fused_multiply_add(typingctx, a, b, c):
    """``a * b + c`` in float32, rounded once (LLVM's ``llvm.fma``: the CPU's own
    fused multiply-add where it has one, an exact emulation where not)."""

    def codegen(context, builder, signature, args):
        single = ir.FloatType()
        fma = builder.module.declare_intrinsic("llvm.fma", [single],
                                               ir.FunctionType(single, [single] * 3))  # fmt: skip
        return builder.call(fma, args)

    return types.float32(types.float32, types.float32, types.float32), codegen


@compiled
def polyak_rows(target: np.ndarray, online: np.ndarray, rows: np.ndarray,
                tau: np.ndarray) -> None:  # fmt: skip
    """``target[k] <- lerp(target[k], online[k], tau[k])`` for each k in ``rows``, in
    place, as ``torch.Tensor.lerp_`` computes it on the CPU: with ``d = online -
    target`` in float32, ``fma(tau, d, target)`` where ``|tau| < 0.5``, else
    ``fma(tau - 1, d, online)``, each rounded once (``tests/test_dqn_math.py``
    holds it to torch's, bit for bit). ``target`` and ``online`` are ``[K, P]``
    float32, ``tau`` ``[K]``."""
    half, one = np.float32(0.5), np.float32(1.0)
    for i in range(rows.size):
        k = rows[i]
        weight, start, end = tau[k], target[k], online[k]
        if abs(weight) < half:
            for j in range(start.size):
                start[j] = _fused_multiply_add(weight, end[j] - start[j], start[j])
        else:
            weight = weight - one
            for j in range(start.size):
                start[j] = _fused_multiply_add(weight, end[j] - start[j], end[j])
