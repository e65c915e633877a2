# Setup 4 (paper Table IV): learned DQN action selection and learned SAC push policy.
id: 4
asp: learned
push: learned
