# Seed 004's Double DQN grid with wind.
extends: grid_ddqn
description: Seed 004's 2^4 grid for Double DQN, with wind
env:
  kwargs:
    enable_wind: true
