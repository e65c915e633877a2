"""Learned policies at inference: their networks, the observations they read, their checkpoint files, and the
plug-ins of the hierarchy (training lives in ``mssearch/rl/``)."""
