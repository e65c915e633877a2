# Setup 5 (beyond the paper): a learned selection of (object, action) over all visible objects, learned push, learned
# grasp (mssearch/policies/learned/selection.py).
id: 5
asp: selection
push: learned
grasp: learned
