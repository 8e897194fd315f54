"""The sweep driver: search spaces, Optuna studies, worker processes, leaderboard, report."""
