"""The learned selection over all visible objects (setup 5): episodes stored by a behaviour policy, and an offline
DQN over (object, action) pairs fitted to them.
"""
