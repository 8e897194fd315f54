# expect: name: expected letters, digits, '_', '-' or '.' (at most 100)
name: "ab\n"
agent: random
trials: 1
budget: {max_episodes: 1}
