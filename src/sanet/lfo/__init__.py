"""Learning from observation: what the recognised state-action trajectories are for.

Exports of trajectories for LfO/IRL tools, the patrol MDP, inverse RL and the paper's
downstream penetration experiment live here; they depend only on the task spec, the
labels and the on-disk formats, never on how the trajectories were recognised.
"""
