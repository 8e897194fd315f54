# random_dqn's first 100 trials, at tpe_dqn's compute: the same space, seed
# and budget, so trial k draws and trains exactly what random_dqn's trial k
# did (a trial's draw and seed depend on the sweep seed and its slot only);
# then tpe_dqn's leaderboard, the top 5 over 5 seeds. 100 trials of 600,000
# env steps and 25 re-runs, as tpe_dqn spends: the two set side by side
# answer whether TPE beats random search at equal compute.
extends: random_dqn
description: random_dqn's first 100 trials and a top-5 leaderboard (tpe_dqn's compute)
experiments: 5
leaderboard:
  top: 5
