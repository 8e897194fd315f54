# expect: env.id: unknown Gymnasium environment 'NoSuchEnv-v0'
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
env: {id: NoSuchEnv-v0}
