# DQN on CartPole-v1 at CleanRL's dqn.py defaults (Huang et al., "CleanRL",
# JMLR 2022; its classic-control benchmark runs the same defaults on
# CartPole-v1, Acrobot-v1 and MountainCar-v0): Adam lr 2.5e-4, replay 10,000,
# gamma 0.99, a hard target copy every 500 env steps, batch 128, epsilon 1 ->
# 0.05 linearly over half of the 500,000 steps, learning from step 10,000, a
# gradient step every 10 env steps, an MLP of 120 and 84 units, squared TD
# error. The grid varies the two settings the update rate hangs on, around
# CleanRL's values; its best 3 are re-run over 5 seeds (CleanRL reports 3).
# Unlike CleanRL, a run stops once its last 100 training episodes average
# the env's threshold (475 here), as Kancharla stopped at 200: DQN with a
# 10,000-transition replay forgets CartPole late, and a run that solved it
# would otherwise be scored on the policy it collapsed to.
description: DQN on CartPole-v1 around CleanRL's dqn.py defaults (2^3 grid, 500k steps)
source: CleanRL
agent: dqn
env: CartPole-v1
sampler: grid
seed: 1
budget:
  max_steps: 500000
  stop_above: 475
eval_episodes: 20
fixed:
  buffer_size: 10000
  gamma: 0.99
  tau: 1.0
  batch_size: 128
  epsilon_schedule: linear
  epsilon_start: 1.0
  epsilon_min: 0.05
  epsilon_decay_steps: 250000
  learning_starts: 10000
  hidden_sizes: [120, 84]
params:
  lr: [2.5e-4, 1.0e-3]
  train_every: [10, 4]
  target_update_interval: [500, 100]
leaderboard:
  top: 3
  seeds: 5
