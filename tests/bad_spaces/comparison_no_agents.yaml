# expect: agents: expected a non-empty mapping, got dict {}
agents: {}
