# @package _global_
# mssearch bench: the command and its own sections (schemas: mssearch/config.py); the
# command line chooses this preset. A section another command owns is not offered here.
# The push and asp suites measure the training envs at push_env.* and asp_env.*.
command: bench
bench: {}
eval: {}
push_env: {}
asp_env: {}
