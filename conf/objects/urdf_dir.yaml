# Every subfolder of root holding a *.urdf, e.g. objects.root=.../pybullet_data/random_urdfs
source: urdf_dir
root: ???
