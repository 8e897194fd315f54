"""Which wind gives Diallo & Chupik's windy heuristic score? The wind strength swept.

Diallo & Chupik's value heuristic scores 153.89 (SEM 3.67) over 1000 episodes
with wind, and does not say how strong the wind was. Gymnasium's defaults
(wind_power 15, turbulence_power 1.5) give 122.84 here (docs/REPRODUCTION.md).
This plays the heuristic, at its document constants, for ``--episodes``
evaluation episodes (each reset with its own seed, as ``sweeper train
--eval-episodes`` does) at each wind power, turbulence scaled with it as the
defaults are (wind / 10), and says for each whether 153.89 lies within the
95% interval of the difference (combined standard errors, theirs and ours).

    python bench/wind_strength.py [--episodes 1000] [--seed 0]

Writes ``results/bench/wind_strength.json``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from scipy import stats

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.base import EnvSpec  # noqa: E402
from agents.evaluation import evaluate  # noqa: E402
from agents.heuristics import ValueHeuristicConfig, ValueHeuristicPolicy  # noqa: E402

THEIRS, THEIR_SEM = 153.89, 3.67  # Diallo & Chupik, 1000 episodes with wind
POWERS = (2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0)  # Gymnasium allows 0-20


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    policy = ValueHeuristicPolicy(ValueHeuristicConfig())
    z = stats.norm.ppf(0.975)
    rows = []
    print(f"| wind_power | turbulence_power | mean (SEM) over {args.episodes} episodes | "
          f"solved | minus 153.89, 95% | within noise | seconds |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for power in POWERS:
        turbulence = power / 10
        env = EnvSpec("LunarLander-v3", {"enable_wind": True, "wind_power": power,
                                         "turbulence_power": turbulence})  # fmt: skip
        start = time.perf_counter()
        returns = evaluate(policy, env, args.episodes, args.seed)
        seconds = time.perf_counter() - start
        mean, sem = float(returns.mean()), float(returns.std(ddof=1) / math.sqrt(len(returns)))
        gap, spread = mean - THEIRS, z * math.hypot(sem, THEIR_SEM)
        within = bool(abs(gap) <= spread)
        rows.append({"wind_power": power, "turbulence_power": turbulence, "mean": mean,
                     "sem": sem, "solved": float((returns >= 200).mean()),
                     "difference": [gap - spread, gap + spread], "within_noise": within,
                     "seconds": round(seconds, 1)})  # fmt: skip
        print(f"| {power:g} | {turbulence:g} | {mean:.2f} ({sem:.2f}) | "
              f"{(returns >= 200).mean():.0%} | {gap:+.2f} [{gap - spread:+.2f}, "
              f"{gap + spread:+.2f}] | {'yes' if within else 'no'} | {seconds:.0f} |",
              flush=True)  # fmt: skip
    target = ROOT / "results" / "bench" / "wind_strength.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    payload = {"date": time.strftime("%Y-%m-%d"), "episodes": args.episodes,
               "seed": args.seed, "rows": rows}  # fmt: skip
    target.write_text(json.dumps(payload, indent=2) + "\n")
    print(f"\nwritten to {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
