# cartpole_dqn's grid and CleanRL's dqn.py defaults, on MountainCar-v0.
extends: cartpole_dqn
description: DQN on MountainCar-v0 around CleanRL's dqn.py defaults (2^3 grid, 500k steps)
env: MountainCar-v0
