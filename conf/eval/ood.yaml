agent_dropout: 0.1
agent_dropout_seed: 0
blank_buffer: false  # diagnostic: the head sees an empty buffer at every step (isolates retrospection)
