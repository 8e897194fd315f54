# Gülsøy's random search (random_dqn: the same 400 configurations, the same
# fixed settings, the same seed) with asynchronous successive halving: every
# trial is evaluated greedily on 10 shared episodes at 37,500 env steps; only
# the best quarter of those evaluated at that rung go on to 150,000, where
# again the best quarter go on to the full 600,000 (37,500 x 4^2). The rungs
# are 600,000 / 4^k so the last one ends at the full budget; a factor of 4
# keeps the search near 40M env steps (random_dqn's spends 240M). Pruned
# trials count towards the 400: the plan is the plan. The top 15 finished
# trials are then re-run over 5 seeds at the full budget, as in random_dqn
# (Table I).
extends: random_dqn
description: Gülsøy's random search with asynchronous successive halving (rungs 37.5k, 150k, 600k steps)
pruner:
  name: successive_halving
  min_resource: 37500
  reduction_factor: 4
  eval_episodes: 10
