"""The grasp-quality network, learned supervised (not reinforcement learning): grasp candidates labelled by lifting
them in physics, and the network fitted to those labels.
"""
