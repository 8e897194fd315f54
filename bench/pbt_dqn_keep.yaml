# pbt_dqn's population 0 with `replay: keep` (README "Population-based
# training"): the same 32 starting members, seeds and rounds, but a member that
# copies another keeps its own replay memory, so the measurement of copy
# against keep differs in that alone.
extends: pbt_dqn
description: pbt_dqn's population 0, each member keeping its own replay memory
trials: 1
pbt:
  replay: keep
