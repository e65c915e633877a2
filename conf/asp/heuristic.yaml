# @package _global_
# Action-selection slot: Mechanical Search's heuristic ASP (asp.grasp_threshold, asp.push_threshold). A setup
# chooses its ASP in its defaults list; asp=NAME on the command line has the last word.
setup:
  asp: heuristic
