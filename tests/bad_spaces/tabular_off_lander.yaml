# expect: env: qlearning_tabular needs LunarLander; CartPole-v1 is CartPoleEnv
agent: qlearning_tabular
trials: 2
env: CartPole-v1
budget: {max_episodes: 10}
