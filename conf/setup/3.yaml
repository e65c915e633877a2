# Setup 3 (paper Table IV): learned DQN action selection, free space push policy.
id: 3
asp: learned
push: fsp
