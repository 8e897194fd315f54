"""A SHA-256 of what the trainer computes, to show that a change to it keeps every run.

Trains the K=32 mix of ``bench/run.py`` (the first 32 trials ``random_dqn``
draws) for ``--steps`` env steps per agent in one population, with members
varied so that every path of a gradient step runs: Double DQN, the Huber
loss, a linear epsilon, three hidden layers, a learner that starts later or
learns every 3 steps (so some ticks update part of a shape group, not all of
it), and a hard target copy. Then trains member 0 alone. Prints one digest per
member (its final weights, every episode's return and mean loss) and one of
them all; the same digest before and after a change means the change trains
every one of these runs bit for bit as before.

    python bench/fingerprint.py [--steps 4000]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.run import ROWS, _row_values  # noqa: E402

# member -> settings changed from the mix's draw
VARIANTS = {
    3: {"double": True},
    5: {"loss": "huber"},
    7: {"epsilon_schedule": "linear", "epsilon_decay_steps": 2000},
    9: {"hidden_sizes": (48, 40, 24)},
    11: {"learning_starts": 1500, "double": True, "loss": "huber"},
    13: {"train_every": 3},
    17: {"tau": 1.0, "target_update_interval": 250},
    19: {"train_every": 3, "learning_starts": 600},
}


def digest(result) -> str:
    sha = hashlib.sha256()
    for name, tensor in sorted((result.weights or {}).items()):
        sha.update(name.encode())
        sha.update(tensor.numpy().tobytes())
    sha.update(np.asarray(result.scores, dtype=np.float64).tobytes())
    if result.losses is not None:
        sha.update(np.asarray(result.losses, dtype=np.float64).tobytes())
    sha.update(str(result.steps).encode())
    return sha.hexdigest()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=4000, help="env steps per agent")
    args = parser.parse_args()

    from agents import Budget, EnvSpec, make_config
    from agents.base import use_one_core
    from agents.dqn import train_population

    use_one_core()
    values = _row_values(ROWS["k32-mix"])
    for member, changes in VARIANTS.items():
        values[member] = {**values[member], **changes}
    configs = [make_config("dqn", v) for v in values]
    seeds = list(range(len(configs)))
    results = train_population(configs, seeds, EnvSpec(), Budget(max_steps=args.steps))
    alone = train_population(configs[:1], seeds[:1], EnvSpec(), Budget(max_steps=args.steps))
    digests = [digest(r) for r in results]
    for member, value in enumerate(digests):
        print(f"member {member:2d}: {value}")
    lone = digest(alone[0])
    print(f"member 0 alone: {lone} ({'the same' if lone == digests[0] else 'DIFFERENT'})")
    print(f"all: {hashlib.sha256(''.join(digests).encode()).hexdigest()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
