"""ament_python package tmd_torque (layout of ros2/demos demo_nodes_py)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tmd_torque"

# Only tmd_torque and its subpackages: colcon puts build/, install/ and log/ inside this root
# package, and a bare find_packages() would pick up whatever lies there.
PYTHON_PACKAGES = find_packages(include=["tmd_torque", "tmd_torque.*"])

# Console scripts: every node, plus the `tmd-torque` command line and the bring-up command.
NODES = {
    "sim_bridge": "tmd_torque.ros.sim_bridge_node:main",
    "impedance_setpoint": "tmd_torque.ros.impedance_node:main",
    "torque_predictor": "tmd_torque.ros.torque_predictor_node:main",
    "voxelizer": "tmd_torque.ros.voxelizer_node:main",
    "state_publisher": "tmd_torque.ros.state_publisher_node:main",
}
TOOLS = {
    "tmd-torque": "tmd_torque.cli:main",
    "bringup": "tmd_torque.ros.bringup:main",
    "grasp_lift_demo": "tmd_torque.ros.grasp_lift_demo:main",
    "recorder": "tmd_torque.ros.recorder_node:main",
    "replay": "tmd_torque.ros.replay:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=PYTHON_PACKAGES,
    # the shipped torque-network weights (safetensors + card) travel with the Python package
    package_data={"tmd_torque.network": ["weights/*.safetensors", "weights/*.json"],
                  # the Fast DDS profile every node process uses (ros/node_main.py)
                  "tmd_torque.ros": ["fastdds_profiles.xml"],
                  # the nodes' parameter schemas (ros/parameters.py)
                  "tmd_torque.ros.params": ["*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/grasps", glob("grasps/*.json")),
        # the hand's URDF (tmd_torque.hand.urdf.hand_urdf, no frame prefix; test_ros_package
        # checks it is the generated one), where ROS tools look: share/<pkg>/urdf/
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    # colcon test runs pytest for an ament_python package that declares it as a test dependency
    # (ros_package/pytest.ini: which tests)
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    maintainer="tmd_torque maintainers",
    maintainer_email="maintainers@tmd-torque.dev",
    description="Real-time grasp torque control for a DLR-Hand-II-class hand (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [f"{name} = {target}" for name, target in {**NODES, **TOOLS}.items()],
    },
)
