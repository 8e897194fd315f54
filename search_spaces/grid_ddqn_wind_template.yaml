# Diallo & Chupik's 2^4 grid under the protocol their code most likely ran
# (issue 34): the widely copied DQN template their wording matches. Its
# optimizer reads a constant learning rate of 5e-4, so the grid's lr is
# searched and recorded but never reaches Adam (optimizer_lr); its target
# network follows by Polyak tau 1e-3 after every learning step (every 4 env
# steps); two hidden layers of 64; 2000 episodes of at most 1000 steps; epsilon
# 1.0 to 0.01 at x0.995 an episode; learning from the first full batch (256,
# the grid's larger: the template starts once its memory holds a batch).
# Every result.json gives the greedy mean beside the last and the best
# 100-episode moving average of training returns, their likely metric.
# Everything else is grid_ddqn_wind's.
extends: grid_ddqn_wind
description: Diallo & Chupik's 2^4 grid for Double DQN, with wind, under the template's protocol (lr 5e-4 whatever the grid says, tau 1e-3)
fixed:
  tau: 0.001
  target_update_interval: 4
  train_every: 4
  optimizer_lr: 0.0005
  learning_starts: 256
