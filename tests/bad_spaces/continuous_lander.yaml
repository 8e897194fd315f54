# expect: env: ddqn needs a discrete action space; LunarLander-v3 has Box(-1.0, 1.0, (2,), float32)
agent: ddqn
trials: 2
env: {id: LunarLander-v3, kwargs: {continuous: true}}
budget: {max_steps: 100}
