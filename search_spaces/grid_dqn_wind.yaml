# Diallo & Chupik's DQN grid with wind (wind_power 15, turbulence 1.5: the defaults).
extends: grid_dqn
description: Diallo & Chupik's 2^4 grid for DQN, with wind
env:
  kwargs:
    enable_wind: true
