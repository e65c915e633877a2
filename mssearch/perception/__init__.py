"""Perception on rendered frames: visible masks, target identification, OOI crops, the free-space metric.

Stand-ins for the paper's perception (§III): the segmentation buffer replaces SD Mask R-CNN, and a visible-pixel
threshold on the target's mask replaces the Siamese network. Nothing here imports pybullet.
"""
