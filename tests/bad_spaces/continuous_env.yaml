# expect: env: dqn needs a discrete action space; Pendulum-v1 has Box(-2.0, 2.0, (1,), float32)
agent: dqn
trials: 2
env: Pendulum-v1
budget: {max_steps: 100}
