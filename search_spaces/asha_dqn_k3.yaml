# asha_dqn at equal compute with three seeds a trial (issue 35): a third of its
# 400 configurations (133, the random sampler's first 133 draws of the same
# space and sweep seed, so each is asha_dqn's configuration of that slot and
# its first seed is asha_dqn's seed of that slot), each trained on 3 seeds side
# by side and scored on their mean. The pruner compares trials on the mean of
# their seeds' greedy evaluations at the same rungs (37,500 and 150,000 env
# steps of each seed; the best quarter go on to 600,000), so the search spends
# about asha_dqn's env steps: 399 runs against 400. The top 15 are re-run
# over 5 fresh seeds, as in asha_dqn.
extends: asha_dqn
description: asha_dqn with 3 seeds a trial over a third of its configurations, at equal compute (rungs 37.5k, 150k, 600k steps of each seed)
experiments: null
trials_per_experiment: null
trials: 133
seeds_per_trial: 3
