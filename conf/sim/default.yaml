# The physics world as mssearch/config.py's SimConfig defines it; this preset changes nothing.
