# `colcon build` / `colcon test` from the repository root: the ament_python package is the root
# itself and the interface package lives in msg_defs/ (colcon does not look inside a package).
build:
  base-paths: [".", "msg_defs"]
list:
  base-paths: [".", "msg_defs"]
test:
  base-paths: [".", "msg_defs"]
