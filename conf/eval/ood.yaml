agent_dropout: 0.1
agent_dropout_seed: 0
