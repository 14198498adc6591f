# A harder out-of-distribution evaluation: the 10 % of the non-target agents that come closest to the target are
# missed in every rollout step (a random 10 % of a SUMO scene rarely includes the vehicle the target reacts to).
agent_dropout: 0.1
agent_dropout_seed: 0
agent_dropout_select: nearest
blank_buffer: false
