"""Reinforcement learning: the sub-POMDP environments (Gymnasium), networks, trainers (TorchRL).

Importing this package registers ``mssearch/Push-v0`` and ``mssearch/ActionSelection-v0`` with Gymnasium.
"""

import gymnasium

if "mssearch/Push-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/Push-v0", entry_point="mssearch.rl.push_env:PushEnv")
if "mssearch/ActionSelection-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/ActionSelection-v0", entry_point="mssearch.rl.asp_env:ActionSelectionEnv")
