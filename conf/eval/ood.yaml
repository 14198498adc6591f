agent_dropout: 0.1
agent_dropout_seed: 0
agent_dropout_select: random  # random (paper) | nearest: the agents that come closest to the target
blank_buffer: false  # diagnostic: the head sees an empty buffer at every step (isolates retrospection)
