"""The floor of each part of a training tick on this core, beside what the trainer spends.

For the K=32 mix of ``bench/run.py`` (``random_dqn``'s first 32 draws, 9 groups
of network shape and batch size), per agent env step, one thread:

- **env step**: LunarLander-v3's own ``step`` without Gymnasium's wrappers (what
  any trainer that steps Gymnasium's env pays), and Box2D's world step alone.
- **learning, matmuls**: the matmuls of the mix's gradient steps (``step_matmuls``),
  each timed at its own size in a stack of 64, so that the call's own cost is
  spread out and what is left is the arithmetic at that size.
- **Adam**: the compiled pass alone (``agents.kernels.adam_rows``) over groups of
  four agents at the mix's sizes: a square root and a division per weight,
  which bound it more than its memory traffic does (also printed: the bytes it
  reads and writes at this core's copy bandwidth).
- **acting**: the matmuls of one observation's forward pass, timed the same way.
- **replay sample**: the generator's own cost of drawing a batch of indices.
- **one numpy call**: the fixed cost of a call on a tiny array, the unit in
  which the rest is overhead.

Prints a Markdown table and writes ``results/bench/floors.json``.

    python bench/floors.py [--repeat 2000]
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


def best_of(function, repeat: int, rounds: int = 5) -> float:
    """Seconds per call of ``function``: the best of ``rounds`` rounds of ``repeat`` calls."""
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeat):
            function()
        best = min(best, (time.perf_counter() - start) / repeat)
    return best


def env_floors(steps: int) -> dict[str, float]:
    from agents.base import EnvSpec

    env = EnvSpec().make().unwrapped
    actions = np.random.default_rng(0).integers(0, 4, steps).tolist()
    spent = [0.0]

    def timed_world() -> None:
        inner = env.world.Step

        def step(*args) -> None:
            begin = time.perf_counter()
            inner(*args)
            spent[0] += time.perf_counter() - begin

        env.world = _WorldProxy(env.world, step)

    for timing_box2d in (False, True):  # the same episodes twice
        env.reset(seed=0)
        if timing_box2d:
            timed_world()
        start = time.perf_counter()
        for action in actions:
            if env.step(action)[2]:
                env.reset()
                if timing_box2d:
                    timed_world()
        if not timing_box2d:
            whole = (time.perf_counter() - start) / steps
    return {"env step, unwrapped": whole * 1e6, "Box2D world step": spent[0] / steps * 1e6}


class _WorldProxy:
    """The env's Box2D world with its ``Step`` timed (everything else passed through)."""

    def __init__(self, world, step) -> None:
        self.__dict__.update(_world=world, Step=step)

    def __getattr__(self, name):
        return getattr(self._world, name)

    def __setattr__(self, name, value):
        setattr(self._world, name, value)


def matmul_rate(size: int = 256) -> float:
    """Multiply-adds per second of a float32 ``size``-cubed matmul on one core."""
    a = np.random.default_rng(0).standard_normal((size, size), dtype=np.float32)
    out = np.empty_like(a)
    seconds = best_of(lambda: np.matmul(a, a, out=out), 200)
    return size**3 / seconds


def matmul_seconds(m: int, k: int, n: int, stack: int = 64) -> float:
    """Seconds of one float32 ``[m, k] @ [k, n]`` at this size, its call cost amortised
    over a stack of ``stack`` of them (as a population's batched matmul computes)."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((stack, m, k), dtype=np.float32)
    b = rng.standard_normal((stack, k, n), dtype=np.float32)
    out = np.empty((stack, m, n), dtype=np.float32)
    return best_of(lambda: np.matmul(a, b, out=out), 50) / stack


def step_matmuls(sizes: tuple[int, ...], batch: int) -> list[tuple[int, int, int]]:
    """The matmul shapes of one gradient step: the online and the target network's
    forward passes over the batch, then the backward pass (every layer's weight
    gradient, the input gradient of all but the first); Double DQN's extra
    forward pass is not counted."""
    layers = list(itertools.pairwise(sizes))
    forward = [(batch, fan_in, fan_out) for fan_in, fan_out in layers]
    weight_grads = [(fan_in, batch, fan_out) for fan_in, fan_out in layers]
    input_grads = [(batch, fan_out, fan_in) for fan_in, fan_out in layers[1:]]
    return forward * 2 + weight_grads + input_grads


def copy_bandwidth(nbytes: int) -> float:
    """Bytes per second moved (read plus written) copying an array of ``nbytes``."""
    src = np.ones(max(nbytes // 4, 1), dtype=np.float32)
    dst = np.empty_like(src)
    seconds = best_of(lambda: np.copyto(dst, src), 200)
    return 2 * src.nbytes / seconds


def adam_seconds(params: int, group: int = 4) -> float:
    """Seconds of the compiled Adam pass for one agent of ``params`` weights, timed
    over a group of ``group`` (its per-row factors fixed)."""
    from agents.kernels import adam_rows

    rng = np.random.default_rng(0)
    p, g, m, v = (rng.standard_normal((group, params), dtype=np.float32) for _ in range(4))
    v = np.abs(v)
    rows = np.arange(group)
    factors = np.full(group, 1e-3, dtype=np.float32), np.full(group, 0.5, dtype=np.float32)
    constants = np.float32(0.1), np.float32(0.999), np.float32(0.001), np.float32(1e-8)
    return best_of(lambda: adam_rows(p, g, m, v, rows, *factors, *constants), 200) / group


def mix_configs():
    import run as bench_run

    from agents import make_config

    rows = bench_run._row_values(bench_run.ROWS["k32-mix"])
    return [make_config("dqn", values) for values in rows]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=2000, help="calls per timing round")
    parser.add_argument("--env-steps", type=int, default=20_000)
    args = parser.parse_args()
    from agents.base import use_one_core

    use_one_core()
    configs = mix_configs()
    obs_dim, n_actions = 8, 4
    macs = matmul_rate()
    learn = act = adam = adam_bytes = 0.0
    timed: dict[tuple[int, int, int], float] = {}

    def seconds(shape: tuple[int, int, int]) -> float:
        if shape not in timed:
            timed[shape] = matmul_seconds(*shape)
        return timed[shape]

    for config in configs:
        sizes = config.network_sizes(obs_dim, n_actions)
        learn += sum(map(seconds, step_matmuls(sizes, config.batch_size))) / config.train_every
        act += sum(seconds((1, a, b)) for a, b in itertools.pairwise(sizes))
        params = config.parameter_count(obs_dim, n_actions)
        adam += adam_seconds(params) / config.train_every
        adam_bytes += params * 4 * 7 / config.train_every  # reads 4 arrays, writes 3
    count = len(configs)
    # Adam's arrays for a group of about 4 agents (32 agents in 9 groups), one step each
    group_bytes = 4 * adam_bytes / count * configs[0].train_every
    bandwidth = copy_bandwidth(int(group_bytes))
    rng = np.random.default_rng(0)
    draws = {b: best_of(lambda b=b: rng.integers(0, 50_000, size=b), args.repeat)
             for b in {c.batch_size for c in configs}}  # fmt: skip
    draw = sum(draws[c.batch_size] / c.train_every for c in configs) / count
    tiny = np.zeros(4, dtype=np.float32)
    call = best_of(lambda: np.add(tiny, tiny, out=tiny), args.repeat * 10)
    floors = {
        **env_floors(args.env_steps),
        "learning, matmuls": learn / count * 1e6,
        "Adam": adam / count * 1e6,
        "Adam's memory traffic": adam_bytes / count / bandwidth * 1e6,
        "acting, matmuls": act / count * 1e6,
        "replay sample, index draws": draw * 1e6,
        "one numpy call": call * 1e6,
    }
    rates = {"float32 matmul at 256 x 256 x 256, multiply-adds/s": macs,
             f"copy bandwidth at {group_bytes / 2**20:.1f} MiB, bytes/s": bandwidth}  # fmt: skip
    print("| part (K=32 mix) | floor, us per agent env step |")
    print("| --- | --- |")
    for part, value in floors.items():
        print(f"| {part} | {value:.2f} |")
    for what, value in rates.items():
        print(f"\n{what}: {value:.3g}", end="")
    print()
    target = ROOT / "results" / "bench" / "floors.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    payload = {"date": time.strftime("%Y-%m-%d"), "floors_us": floors, "rates": rates}
    target.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"written to {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
