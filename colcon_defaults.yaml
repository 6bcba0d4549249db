# `colcon build` / `colcon test` from the repository root (what scripts/setup.sh runs): the
# packages of this repository, without crawling the rest of the tree (out/, data/, ...). In a
# workspace (the repository cloned as ws/src/tmd_torque) colcon finds the same packages by
# itself: see colcon.pkg.
build:
  base-paths: ["ros_package", "msg_defs", "third_party"]
list:
  base-paths: ["ros_package", "msg_defs", "third_party"]
test:
  base-paths: ["ros_package", "msg_defs", "third_party"]
