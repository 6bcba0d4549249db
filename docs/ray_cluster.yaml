# Ray cluster launcher configuration for `tmd-torque data generate --address auto`
# (docs/DATASET.md, "Generating on a cluster"). Use: `ray up docs/ray_cluster.yaml`, then
# `ray submit` / `ray attach` as shown there; `ray down docs/ray_cluster.yaml` ends it.
#
# Provider "local": machines you already have (on-premise or rented), reachable over SSH with
# Python 3.11. Fill in head_ip / worker_ips and auth for your site; for a cloud provider replace
# the provider block with Ray's aws / gcp / azure one (same setup and start commands) or run the
# same `ray start` commands in KubeRay's RayCluster pod templates.
cluster_name: tmd-torque-data

provider:
  type: local
  head_ip: 10.0.0.10            # your head machine (the driver runs here)
  worker_ips: [10.0.0.11, 10.0.0.12, 10.0.0.13]

auth:
  ssh_user: ubuntu
  ssh_private_key: ~/.ssh/id_ed25519

# the repository goes to every node (the package itself is also shipped by the driver:
# runtime_env py_modules, tmd_torque/parallel.py); its dependencies are installed per node
file_mounts:
  "~/tmd_torque": "."

setup_commands:
  - python3.11 -m venv ~/tmd_venv
  - ~/tmd_venv/bin/pip install -q -r ~/tmd_torque/requirements/core.txt
    -c ~/tmd_torque/requirements/constraints.txt

# the label tasks are single-threaded (one CPU each); more threads per task only contend
initialization_commands: []
head_setup_commands: []
worker_setup_commands: []

# the head runs the driver only (it writes every shard and the manifest): no label tasks there
head_start_ray_commands:
  - ~/tmd_venv/bin/ray stop
  - >-
    OMP_NUM_THREADS=1 ~/tmd_venv/bin/ray start --head --port=6379 --num-cpus=0
    --autoscaling-config=~/ray_bootstrap_config.yaml
worker_start_ray_commands:
  - ~/tmd_venv/bin/ray stop
  - OMP_NUM_THREADS=1 ~/tmd_venv/bin/ray start --address=$RAY_HEAD_IP:6379

min_workers: 3
max_workers: 3
idle_timeout_minutes: 10
