# expect: params.buffer_size: a trial would need 69.1 TiB of memory (replay buffer 69.1 TiB, networks 97.6 KiB, batch 109.8 KiB), this machine has
agent: dqn
trials: 2
budget: {max_steps: 100}
params:
  buffer_size: [100000, 1000000000000]
