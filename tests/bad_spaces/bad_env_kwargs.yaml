# expect: env.kwargs: LunarLander-v3 rejected them
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
env:
  kwargs: {enable_wnd: true}
