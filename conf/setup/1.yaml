# Setup 1 (paper Table IV): the original Mechanical Search pipeline.
id: 1
asp: heuristic
push: fsp
