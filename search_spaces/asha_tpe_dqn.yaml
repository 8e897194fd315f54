# asha_dqn with Optuna's TPE choosing the configurations in place of random
# draws: Gülsøy's categorical space and fixed settings, 400 trials, the same
# successive halving (rungs 37,500, 150,000 and 600,000 env steps), the same
# seed and the same top-15 x 5-seed leaderboard. Against asha_dqn it answers
# whether TPE beats random search at equal compute, on seed 001's own space
# (tpe_dqn searches a wider, continuous one with 100 trials). TPE learns from
# pruned trials too: they rank by the rung they reached, then their score.
extends: asha_dqn
description: TPE over Gülsøy's space with asynchronous successive halving (asha_dqn, TPE in place of random)
sampler: tpe
