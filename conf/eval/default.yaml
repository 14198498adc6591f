# Evaluation options. agent_dropout > 0 runs the out-of-distribution evaluation (paper: 0.1): that fraction of the
# non-target agents is removed in every rollout step of each validation scenario.
agent_dropout: 0.0
agent_dropout_seed: 0
agent_dropout_select: random  # random (paper) | nearest: the agents that come closest to the target
blank_buffer: false  # diagnostic: the head sees an empty buffer at every step (isolates retrospection)
