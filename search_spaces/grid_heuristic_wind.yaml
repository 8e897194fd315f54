# The heuristic grid with wind (seed 004: 153.89, SEM 3.67, over 1000 episodes).
extends: grid_heuristic
description: Grid around seed 004's heuristic constants, with wind
env:
  kwargs:
    enable_wind: true
