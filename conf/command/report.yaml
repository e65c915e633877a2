# @package _global_
# mssearch report: the command and its own sections (schemas: mssearch/config.py); the
# command line chooses this preset. A section another command owns is not offered here.
command: report
report: {}
