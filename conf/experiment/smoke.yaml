# @package _global_
# Tiny sizes for a quick end-to-end check.
heap: 5
eval:
  episodes: 2
bench:
  repeats: 2
