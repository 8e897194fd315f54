"""Diallo & Chupik's MCTS under both readings of its step 3, over the simulation count.

Their MCTS (c = 600, depth 100, 40 ms a decision) scores 64.2 over 1000
episodes. Step 3 assigns an expanded node's Q values "from the previously
discussed Heuristic Policy", which reads two ways (``agents.mcts``):
``node_q: model_step`` (a model step per action, Q = r + gamma V(s')) and
``node_q: heuristic`` (the heuristic's own action values at the node, no model
step). This plays each at 1, 2, 4, 8 and 28 simulations a decision (28 is
what 40 ms buys here with model steps) for ``--episodes`` evaluation episodes,
and gives each mean with its 95% Student's t interval and whether 64.2 lies
inside it.

    python bench/mcts_sweep.py [--episodes 20] [--seed 0] [--only heuristic:4,model_step:28]

Writes ``results/bench/mcts_sweep.json`` after every setting (a rerun with
``--only`` adds to it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from agents.base import EnvSpec  # noqa: E402
from agents.evaluation import evaluate  # noqa: E402
from agents.mcts import MCTSConfig, MCTSPolicy  # noqa: E402
from sweeper.results import intervals  # noqa: E402

THEIRS = 64.2  # Diallo & Chupik, 1000 episodes
RULES = ("model_step", "heuristic")
SIMULATIONS = (1, 2, 4, 8, 28)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", help="comma-separated rule:simulations settings")
    args = parser.parse_args()
    settings = [(rule, sims) for rule in RULES for sims in SIMULATIONS]
    if args.only:
        wanted = [tuple(item.split(":")) for item in args.only.split(",")]
        settings = [(rule, int(sims)) for rule, sims in wanted]
        bad = [f"{r}:{s}" for r, s in settings if r not in RULES]
        if bad:
            parser.error(f"--only: unknown rule in {', '.join(bad)}; expected {', '.join(RULES)}")
    target = ROOT / "results" / "bench" / "mcts_sweep.json"
    rows = json.loads(target.read_text())["rows"] if target.exists() else {}
    env = EnvSpec()
    print(f"| node_q | simulations | mean over episodes, 95% CI | solved | holds {THEIRS} | "
          "ms a decision |")  # fmt: skip
    print("| --- | --- | --- | --- | --- | --- |")
    for rule, sims in settings:
        config = MCTSConfig(c=600.0, max_depth=100, simulations=sims, node_q=rule)
        policy = MCTSPolicy(config, env)
        start = time.perf_counter()
        returns = evaluate(policy, env, args.episodes, args.seed)
        seconds = time.perf_counter() - start
        decisions = policy.simulations_run / sims
        low, high = intervals.interval(returns)
        mean = float(returns.mean())
        rows[f"{rule}:{sims}"] = {
            "node_q": rule, "simulations": sims, "episodes": len(returns), "mean": mean,
            "ci": [low, high], "solved": float((returns >= 200).mean()),
            "holds_theirs": bool(low <= THEIRS <= high), "seconds": round(seconds, 1),
            "ms_per_decision": 1000 * seconds / max(decisions, 1),
        }  # fmt: skip
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(json.dumps({"date": time.strftime("%Y-%m-%d"), "seed": args.seed,
                                      "rows": rows}, indent=2) + "\n")  # fmt: skip
        r = rows[f"{rule}:{sims}"]
        print(f"| {rule} | {sims} | {mean:.2f} over {len(returns)}, [{low:.2f}, {high:.2f}] | "
              f"{r['solved']:.0%} | {'yes' if r['holds_theirs'] else 'no'} | "
              f"{r['ms_per_decision']:.1f} |", flush=True)  # fmt: skip
    print(f"\nwritten to {target}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
