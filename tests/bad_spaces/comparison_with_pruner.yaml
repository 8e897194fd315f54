# expect: pruner: a comparison trains one trial per agent: nothing to prune
agents: {random: , dqn: }
budget: {max_steps: 1000}
pruner: median
