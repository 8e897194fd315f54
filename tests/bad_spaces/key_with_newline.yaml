# expect: a\nb: unknown key; expected one of agent, agents, budget
agent: random
trials: 1
budget: {max_episodes: 1}
"a\nb": 1
