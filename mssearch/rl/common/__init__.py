"""What the trainers share: the collection and update loop, the checkpoint and replay protocol, learning curves, and
the symmetry augmentations of replay samples.
"""
