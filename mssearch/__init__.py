"""mssearch: Mechanical Search experiments with hierarchical push/grasp policies in PyBullet."""

__version__ = "0.1.0"
