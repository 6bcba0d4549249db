"""The nodes' parameter schemas: one YAML file per node (``<node>.yaml`` beside this module),
the parameters several nodes share (``shared.yaml``) and those of every managed node
(``managed.yaml``), read by ``tmd_torque.ros.parameters``. The config/*.yaml files only
override values."""
