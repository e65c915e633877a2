# @package _global_
# Action-selection slot: the learned DQN ASP of paper §V (asp.checkpoint).
setup:
  asp: learned
