# @package _global_
# mssearch train selection: the command and its own sections (schemas: mssearch/config.py); the
# command line chooses this preset. A section another command owns is not offered here.
command: train_selection
train: {}
selection_data: {}
selection_train: {}
