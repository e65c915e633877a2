"""Reinforcement learning: the sub-POMDP environments (Gymnasium) and their TorchRL trainers.

Importing this package registers ``mssearch/Push-v0`` and ``mssearch/ActionSelection-v0`` with Gymnasium.
"""

import gymnasium

if "mssearch/Push-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/Push-v0", entry_point="mssearch.rl.push_env:make_push_env")
if "mssearch/ActionSelection-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/ActionSelection-v0", entry_point="mssearch.rl.asp_env:make_asp_env")
