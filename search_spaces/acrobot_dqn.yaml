# cartpole_dqn's grid and CleanRL's dqn.py defaults, on Acrobot-v1.
extends: cartpole_dqn
description: DQN on Acrobot-v1 around CleanRL's dqn.py defaults (2^3 grid, 500k steps)
env: Acrobot-v1
# It trains to the end of its budget as CleanRL's runs do: cartpole_dqn's
# stop at CartPole's threshold is not inherited.
budget:
  stop_above: null
