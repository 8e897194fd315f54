"""Every seed method once, with the seed document's settings, next to its published figure.

Runs one ``sweeper train`` per row (one process, one core at a time), reads
the trial's ``result.json`` and ``eval.npy`` back and writes
``results/bench/reproduce.json`` and a Markdown table on stdout, which
``docs/REPRODUCTION.md`` quotes. Each row's command is printed as run, so it
can be repeated by hand. Slow rows dominate: MCTS's 150 evaluation episodes
(2 h 11 min on one core beside two sweeps, 2026-12-16), then Slides 2019's
DQN over 1M env steps and DDQN over 2000 episodes (4 to 10 minutes each).

    python bench/reproduce.py [--only NAME,NAME] [--mcts-episodes 20]

The whole sweeps and measurements of ``docs/REPRODUCTION.md``'s other
sections are rerun by name, their commands one after the other from the
project's root (a sweep resumes where it stopped, and one run to the end
only prints its leaderboard again); ``--sections`` lists them:

    python bench/reproduce.py --section grid_dqn,wind_grids
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
SWEEPER = str(Path(sys.executable).parent / "sweeper")
OUT = ROOT / "results" / "reproduce"
ONE_THREAD = {**os.environ, "OMP_NUM_THREADS": "1"}  # every command's environment

# name, the seed's figure, the arguments of `sweeper train`
ROWS: list[tuple[str, str, list[str]]] = [
    ("random", "Slides 2019: -175.4 over 100 episodes, -182.2 over 10000",
     ["random", "--eval-episodes", "1000"]),
    ("heuristic_gym", "Powered Landing: average 117, 95% of landings solved",
     ["heuristic_gym", "--eval-episodes", "1000"]),
    ("heuristic_value", "Diallo & Chupik: 231.56 (SEM 1.69) over 1000 episodes",
     ["heuristic_value", "--eval-episodes", "1000"]),
    ("heuristic_value_wind", "Diallo & Chupik: 153.89 (SEM 3.67) over 1000 episodes, wind",
     ["heuristic_value", "--eval-episodes", "1000", "--env-set", "enable_wind=true"]),
    ("sarsa_tabular", "Slides 2019: a rising training curve over 20k episodes (no figure given)",
     ["sarsa_tabular", "--set", "alpha=0.2", "--set", "gamma=0.95", "--episodes", "20000"]),
    ("qlearning_tabular", "Diallo & Chupik: fails (unbounded dictionaries, 40 GB)",
     ["qlearning_tabular", "--set", "alpha=0.2", "--set", "gamma=0.95", "--episodes", "20000"]),
    ("sarsa_linear", "Slides 2019: -126.87 mean of the last 100 of 10000 training episodes",
     ["sarsa_linear", "--set", "alpha=0.1", "--set", "gamma=0.9", "--episodes", "10000"]),
    # 28 simulations of a full expansion take about Diallo & Chupik's 40 ms an action on
    # this project's machine; a fixed count makes the result the same on any machine.
    ("mcts", "Diallo & Chupik: 64.2 over 1000 episodes (c 600, depth 100, 40 ms an action)",
     ["mcts", "--set", "c=600", "--set", "max_depth=100", "--set", "simulations=28",
      "--episodes", "1"]),
    ("slides_dqn", "Slides 2019: DQN, MLP 8x500x200x100x4, mean 265 after 1 million iterations",
     ["dqn", "--set", "hidden_sizes=[500, 200, 100]", "--set", "tau=1.0",
      "--set", "target_update_interval=1000", "--steps", "1000000"]),
    ("dqn", "Gülsøy: Configuration-3 averages 238.46 over 5 seeds",
     ["dqn", "--set", "lr=5e-4", "--set", "gamma=0.99", "--set", "batch_size=128",
      "--set", "hidden_size=128"]),
    # Table III's point is batch 64; the text also says "the same hyperparameters
    # configuration as the DQN" (batch 256): both readings (docs/REPRODUCTION.md)
    ("ddqn", "Diallo & Chupik: best DDQN 261 without wind (Table III: 1e5, 64, 0.999, 1e-4)",
     ["ddqn", "--set", "buffer_size=100000", "--set", "batch_size=64", "--set", "gamma=0.999",
      "--set", "lr=1e-4", "--set", "tau=0.001", "--set", "target_update_interval=4",
      "--set", "hidden_size=64", "--episodes", "2000"]),
    ("ddqn_batch256", "Diallo & Chupik: DDQN 261 read at the DQN's point (1e5, 256, 0.999, 1e-4)",
     ["ddqn", "--set", "buffer_size=100000", "--set", "batch_size=256", "--set", "gamma=0.999",
      "--set", "lr=1e-4", "--set", "tau=0.001", "--set", "target_update_interval=4",
      "--set", "hidden_size=64", "--episodes", "2000"]),
    ("powered_dqn", "Powered Landing: DQN average 86 after 171,911 steps, 50% solved",
     ["dqn", "--set", "epsilon_decay=0.996", "--set", "lr=1e-3", "--set", "buffer_size=1000000",
      "--set", "batch_size=64", "--set", "hidden_size=64", "--steps", "171911"]),
    ("powered_ddqn", "Powered Landing: DDQN -228 after 487,000 steps (failed)",
     ["ddqn", "--set", "epsilon_start=0.9", "--set", "epsilon_decay=0.9993", "--set", "lr=1e-4",
      "--set", "buffer_size=5000", "--set", "batch_size=64", "--set", "hidden_size=64",
      "--steps", "487000"]),
]  # fmt: skip


def _sweep(space: str) -> list[str]:
    return [SWEEPER, "run", space]


PYTHON = sys.executable
DIALLO_GRIDS = ("grid_dqn", "grid_dqn_wind", "grid_ddqn", "grid_ddqn_wind")
# The other sections of docs/REPRODUCTION.md, by name: their commands in order.
SECTIONS: dict[str, list[list[str]]] = {
    "kancharla_grid": [_sweep("grid_epsilon_gamma99")],
    "random_dqn": [_sweep("random_dqn")],
    "asha_dqn": [_sweep("asha_dqn")],
    **{name: [_sweep(name)] for name in DIALLO_GRIDS},
    "wind_grids": [*map(_sweep, DIALLO_GRIDS), [PYTHON, "bench/wind_grids.py"]],
    "wind": [[PYTHON, "bench/wind.py", "--episodes", "1000", "--seed", "0"],
             [PYTHON, "bench/wind.py", "--episodes", "1000", "--seed", "1"]],
    "tpe_against_random": [_sweep("asha_dqn"), _sweep("asha_tpe_dqn"),
                           [PYTHON, "bench/compare_search.py", "asha_dqn", "asha_tpe_dqn"]],
    "tpe_dqn": [_sweep("tpe_dqn"), _sweep("random_dqn_100"),
                [PYTHON, "bench/compare_search.py", "random_dqn_100", "tpe_dqn",
                 "--out", "docs/images/tpe_dqn_against_random.png"]],
    "classic_control": [_sweep("cartpole_dqn"), _sweep("acrobot_dqn"), _sweep("mountaincar_dqn")],
}  # fmt: skip


def shown(command: list[str]) -> str:
    """A command as a reader would type it from the project's root."""
    head = {SWEEPER: "sweeper", PYTHON: "python"}.get(command[0], command[0])
    return shlex.join([head, *command[1:]])


def wait_through_ctrl_c(process: subprocess.Popen) -> int:
    """The command's exit code. Ctrl-C reaches the command too, and a sweep
    stops cleanly on it, so this waits for it rather than killing it."""
    while True:
        try:
            return process.wait()
        except KeyboardInterrupt:
            continue


def run_sections(names: list[str]) -> int:
    """Every command of the named sections, in order; stops at the first that fails."""
    for name in names:
        for command in SECTIONS[name]:
            print(f"[{name}] $ {shown(command)}", flush=True)
            code = wait_through_ctrl_c(subprocess.Popen(command, cwd=ROOT, env=ONE_THREAD))
            if code in (130, -signal.SIGINT):
                print(f"reproduce: section {name} stopped; the same command resumes it",
                      file=sys.stderr)  # fmt: skip
                return 130
            if code != 0:
                print(f"reproduce: section {name}: {shown(command)} failed (exit {code})",
                      file=sys.stderr)  # fmt: skip
                return 1
    return 0


def measure(name: str, args: list[str]) -> dict:
    from sweeper.results import trial_files

    out = OUT / name
    command = [SWEEPER, "train", *args, "--out", str(out)]
    print("$", shlex.join(["sweeper", "train", *args]), flush=True)
    done = subprocess.run(command, capture_output=True, text=True, env=ONE_THREAD)
    if done.returncode != 0:
        raise SystemExit(f"{name}: sweeper train failed ({done.returncode}): {done.stderr}")
    result, scores = trial_files.read_result(out), trial_files.read_scores(out)
    returns = trial_files.read_eval(out)
    if returns is None:
        raise SystemExit(f"{name}: sweeper train left no {trial_files.EVAL} in {out}")
    return {
        "name": name,
        "command": shlex.join(["sweeper", "train", *args]),
        "eval_mean": float(returns.mean()),
        "eval_std": float(returns.std(ddof=1)) if len(returns) > 1 else math.nan,
        "eval_sem": float(returns.std(ddof=1) / math.sqrt(len(returns))) if len(returns) > 1
        else math.nan,
        "eval_episodes": len(returns),
        "solved_share": float((returns >= 200).mean()),
        "train_steps": result["steps"],
        "train_episodes": result["episodes"],
        "train_last100": float(scores[-100:].mean()) if len(scores) else math.nan,
        "wall_time_s": round(result["wall_time_s"], 1),  # training and evaluation
    }  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="comma-separated row names")
    parser.add_argument("--mcts-episodes", type=int, default=150,
                        help="evaluation episodes of the MCTS row (~40 ms an action)")  # fmt: skip
    parser.add_argument("--section", help="comma-separated section names (see --sections): "
                        "rerun those sections instead of the rows")  # fmt: skip
    parser.add_argument("--sections", action="store_true",
                        help="list the sections and their commands, run nothing")  # fmt: skip
    args = parser.parse_args()
    if args.sections:
        for name, commands in SECTIONS.items():
            print(name)
            for command in commands:
                print(f"    {shown(command)}")
        return 0
    if args.section:
        names = args.section.split(",")
        unknown = [name for name in names if name not in SECTIONS]
        if unknown:
            parser.error(f"--section: no section {', '.join(map(repr, unknown))}; "
                         f"expected one of {', '.join(SECTIONS)}")  # fmt: skip
        return run_sections(names)
    wanted = set(args.only.split(",")) if args.only else None
    row_names = [name for name, _, _ in ROWS]
    unknown = sorted((wanted or set()) - set(row_names))
    if unknown:
        parser.error(f"--only: no row {', '.join(map(repr, unknown))}; "
                     f"expected some of {', '.join(row_names)}")  # fmt: skip
    target = ROOT / "results" / "bench" / "reproduce.json"
    rows = json.loads(target.read_text())["rows"] if target.exists() else {}
    for name, figure, train_args in ROWS:
        if wanted and name not in wanted:
            continue
        if name == "mcts":
            train_args = [*train_args, "--eval-episodes", str(args.mcts_episodes)]
        rows[name] = {**measure(name, train_args), "seed_figure": figure}
        target.parent.mkdir(parents=True, exist_ok=True)
        payload = {"date": time.strftime("%Y-%m-%d"), "rows": rows}
        target.write_text(json.dumps(payload, indent=2) + "\n")  # after every row: resumable
        r = rows[name]
        print(f"  {name}: {r['eval_mean']:.2f} (SEM {r['eval_sem']:.2f}) over "
              f"{r['eval_episodes']} episodes, {r['wall_time_s']:.0f} s", flush=True)  # fmt: skip
    print("\n| method | seed figure | measured: greedy mean (SEM), episodes | training | wall |")
    print("| --- | --- | --- | --- | --- |")
    for name, _, _ in ROWS:
        if name in rows:
            r = rows[name]
            measured = f"{r['eval_mean']:.2f} ({r['eval_sem']:.2f}), {r['eval_episodes']}"
            training = (f"{r['train_steps']} steps, {r['train_episodes']} episodes, "
                        f"last 100: {r['train_last100']:.2f}")  # fmt: skip
            print(f"| `{name}` | {r['seed_figure']} | {measured} | {training} "
                  f"| {r['wall_time_s']:.0f} s |")  # fmt: skip
    print(f"\nwritten to {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
