# cartpole_dqn's grid and CleanRL's dqn.py defaults, on Acrobot-v1.
extends: cartpole_dqn
description: DQN on Acrobot-v1 around CleanRL's dqn.py defaults (2^3 grid, 500k steps)
env: Acrobot-v1
