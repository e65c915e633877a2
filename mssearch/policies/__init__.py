"""Policies of the hierarchy (paper §III): object ranking, grasp and push policies, action selection."""
