# Diallo & Chupik's Double DQN grid with wind.
extends: grid_ddqn
description: Diallo & Chupik's 2^4 grid for Double DQN, with wind
env:
  kwargs:
    enable_wind: true
