# The heuristic grid with wind (Diallo & Chupik: 153.89, SEM 3.67, over 1000 episodes).
extends: grid_heuristic
description: Grid around Diallo & Chupik's heuristic constants, with wind
env:
  kwargs:
    enable_wind: true
