# Diallo & Chupik: a 2^4 grid for DQN, 2000 episodes a run.
# The paper's DQN follows its Algorithm 1 ("every C steps reset Q^ = Q"): a
# hard target copy. C and the network are not given; we use C = 1000 env steps
# and two hidden layers of 64 (Powered Landing's network).
description: Diallo & Chupik's 2^4 grid for DQN, no wind
source: Diallo & Chupik
agent: dqn
env:
  id: LunarLander-v3
  kwargs:
    enable_wind: false
sampler: grid
seed: 4
budget:
  max_episodes: 2000
eval_episodes: 100
fixed:
  hidden_size: 64
  layers: 2
  tau: 1.0
  target_update_interval: 1000
params:
  buffer_size: [10000, 100000]
  batch_size: [64, 256]
  gamma: [0.99, 0.999]
  lr: [1.0e-4, 1.0e-7]
leaderboard:
  top: 3
  seeds: 5
