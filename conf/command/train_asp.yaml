# @package _global_
# mssearch train asp: the command and its own sections (schemas: mssearch/config.py); the
# command line chooses this preset. A section another command owns is not offered here.
command: train_asp
train: {}
dqn: {}
asp_env: {}
