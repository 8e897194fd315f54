# Diallo & Chupik's grid for Double DQN, whose target network follows the online one
# by Polyak averaging with tau = 0.001 (the paper's value) after every gradient step.
extends: grid_dqn
description: Diallo & Chupik's 2^4 grid for Double DQN, no wind
agent: ddqn
fixed:
  tau: 0.001
  target_update_interval: 4
