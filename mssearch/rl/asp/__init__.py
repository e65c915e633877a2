"""The action-selection policy (paper §V): the action-selection sub-POMDP as a Gymnasium env, DQN with TorchRL, and
DQfD-style pretraining on stored episodes.
"""
