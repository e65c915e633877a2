# @package _global_
# mssearch train grasp: the command and its own sections (schemas: mssearch/config.py); the
# command line chooses this preset. A section another command owns is not offered here.
command: train_grasp
train: {}
grasp_data: {}
grasp_train: {}
