# expect: agents.ppo: unknown agent; expected one of dqn, ddqn, random
agents:
  random: {}
  ppo: {}
