# Kancharla's follow-up: the same grid with gamma 0.99 added (4 x 3 x 4 x 5 = 240).
extends: grid_epsilon
description: Kancharla's grid with gamma 0.99 added
params:
  gamma: [1.0, 0.5, 0.3, 0.1, 0.99]
