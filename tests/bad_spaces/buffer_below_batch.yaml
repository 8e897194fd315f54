# expect: fixed.buffer_size: must hold at least one batch (64), got 10
agent: dqn
sampler: random
trials: 2
budget: {max_steps: 100}
fixed: {buffer_size: 10, batch_size: 64}
