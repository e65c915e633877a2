# @package _global_
# Grasp slot: the analytic antipodal planner (its settings: grasp.*). A setup may choose another in its defaults
# list; grasp=NAME on the command line has the last word. mssearch/policies/setups.py's REGISTRY builds it.
setup:
  grasp: analytic
