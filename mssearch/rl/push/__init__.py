"""The push policy (paper §IV): the push sub-POMDP as a Gymnasium env, SAC with TorchRL, and its evaluation against
random pushes and the FSP.
"""
