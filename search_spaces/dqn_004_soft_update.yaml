# Issue 34, item 3: dqn_004_hard_copy with the document's target update
# instead, Polyak tau 1e-3 after every learning step (every 4 env steps), as
# grid_dqn_template has it. Nothing else differs; see dqn_004_hard_copy.
extends: dqn_004_hard_copy
description: Diallo & Chupik's DQN point without wind, Polyak tau 1e-3 every learning step, 6 seeds
fixed:
  tau: 0.001
  target_update_interval: 4
