"""The physics world; the only package that imports pybullet."""
