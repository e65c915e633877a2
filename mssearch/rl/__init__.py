"""Training, one package per trained component: ``push`` (SAC, paper §IV), ``asp`` (DQN, paper §V), ``grasp`` (the
grasp-quality network, supervised on labels from physics) and ``selection`` (offline DQN over every object's grasp
and push, setup 5); ``common`` holds the loop, the checkpoint protocol, curves and augmentations they share.

Importing this package registers ``mssearch/Push-v0`` and ``mssearch/ActionSelection-v0`` with Gymnasium.
"""

import gymnasium

if "mssearch/Push-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/Push-v0", entry_point="mssearch.rl.push.env:make_push_env")
if "mssearch/ActionSelection-v0" not in gymnasium.registry:
    gymnasium.register(id="mssearch/ActionSelection-v0", entry_point="mssearch.rl.asp.env:make_asp_env")
