# expect: env: random needs a discrete action space; Pendulum-v1 has Box(-2.0, 2.0, (1,), float32)
sampler: grid
env: Pendulum-v1
agents:
  random: {budget: {max_episodes: 2}}
