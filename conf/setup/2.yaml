# Setup 2 (paper Table IV): heuristic action selection, learned SAC push policy.
id: 2
asp: heuristic
push: learned
