"""Reinforcement learning: the sub-POMDP environments (Gymnasium), networks, trainers (TorchRL).

Importing this package registers ``mssearch/Push-v0`` with Gymnasium.
"""

import gymnasium

if "mssearch/Push-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/Push-v0", entry_point="mssearch.rl.push_env:PushEnv")
