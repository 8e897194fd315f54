# expect: agents.ppo: unknown agent 'ppo'; known agents: dqn, ddqn, random
agents:
  random: {}
  ppo: {}
