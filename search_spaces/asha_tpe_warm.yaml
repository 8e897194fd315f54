# Issue 36, item 3: does TPE find anything better than Gülsøy's Configuration-3
# when it starts from it? asha_tpe_dqn (TPE with asha_dqn's successive halving
# over random_dqn's space) with its first five slots given: asha_dqn's top five
# at 09cbd71 (docs/REPRODUCTION.md, "Gülsøy's random search with successive
# halving"), Configuration-3 first. They train as any trial (the pruner judges
# them too); TPE draws the other 395 knowing them. Compare its leaderboard
# with asha_tpe_dqn's (`sweeper report asha_tpe_warm --compare asha_tpe_dqn`).
extends: asha_tpe_dqn
description: asha_tpe_dqn started from asha_dqn's top five (Configuration-3 first)
enqueue:
  - {lr: 0.0005, gamma: 0.99, batch_size: 128, hidden_size: 128}
  - {lr: 0.0005, gamma: 0.99, batch_size: 32, hidden_size: 128}
  - {lr: 0.005, gamma: 0.99, batch_size: 128, hidden_size: 32}
  - {lr: 0.005, gamma: 0.99, batch_size: 32, hidden_size: 64}
  - {lr: 0.005, gamma: 0.99, batch_size: 32, hidden_size: 128}
