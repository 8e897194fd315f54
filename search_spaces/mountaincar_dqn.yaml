# cartpole_dqn's grid and CleanRL's dqn.py defaults, on MountainCar-v0.
extends: cartpole_dqn
description: DQN on MountainCar-v0 around CleanRL's dqn.py defaults (2^3 grid, 500k steps)
env: MountainCar-v0
# It trains to the end of its budget as CleanRL's runs do: cartpole_dqn's
# stop at CartPole's threshold is not inherited.
budget:
  stop_above: null
