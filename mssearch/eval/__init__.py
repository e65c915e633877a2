"""Evaluation: rollouts, the worker pool, episode records and reports (paper §VII)."""
