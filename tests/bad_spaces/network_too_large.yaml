# expect: fixed: a trial would need 177.6 PiB of memory (replay buffer 7.2 MiB, networks 177.6 PiB, batch 143.1 GiB), this machine has
agent: dqn
trials: 2
budget: {max_steps: 100}
fixed: {hidden_size: 100000000}
