# @package _global_
# mssearch bench: the command and its own sections (schemas: mssearch/config.py); the
# command line chooses this preset. A section another command owns is not offered here.
command: bench
bench: {}
eval: {}
