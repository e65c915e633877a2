# @package _global_
# Push slot: the free space push policy (fsp.*). A setup chooses its push in its defaults list; push=NAME on the
# command line has the last word. mssearch/policies/setups.py's REGISTRY builds it.
setup:
  push: fsp
