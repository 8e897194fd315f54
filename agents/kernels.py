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
