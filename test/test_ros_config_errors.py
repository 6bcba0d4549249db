"""A node started with a configuration it cannot run with ends at once with exit status 2 and
ONE line on stderr, ``<executable>: error: <what is wrong>``, no traceback (the executables as
`ros2 run tmd_torque <exe>` starts them)."""

import os
import subprocess

import pytest

pytest.importorskip("rclpy")
from tmd_torque.ros.bringup import executable_path  # noqa: E402

# the executables start DDS (rclpy.init) in processes of their own, which conftest's import scan
# cannot see
pytestmark = pytest.mark.ros

CASES = [
    ("recorder", [], "parameter 'output' (the bag directory) is required"),
    ("torque_predictor", ["-p", "predictor:=bogus"],
     "torque_predictor: predictor: 'bogus' is not one of ["),
    ("impedance_setpoint", ["-p", "ramp.rate_n_per_s:=1000.0"], "ramp.rate_n_per_s"),
    ("impedance_setpoint", ["-p", "ramp.f_g_start_n:=25.0"],
     "f_g_start_n must not exceed f_g_max_n"),
    ("sim_bridge", ["-p", "control_rate_hz:=500"],
     "control_rate_hz: expected double (write floats as 1.0, not 1)"),
    ("voxelizer", ["-p", "object_mesh:=/nonexistent/mesh.stl"], "does not exist"),
    ("recorder", ["-p", "output:=/tmp/x", "-p", "topics:=[bogus_topic]"],
     "topics: 'bogus_topic' is not one of"),
]


@pytest.mark.parametrize("exe,args,why", CASES, ids=[f"{c[0]}-{i}" for i, c in enumerate(CASES)])
def test_one_line_and_no_traceback(exe, args, why):
    env = {**os.environ, "TMD_NO_PDEATHSIG": "1", "RCUTILS_LOGGING_USE_STDOUT": "0"}
    proc = subprocess.run([executable_path(exe), "--ros-args", *args], capture_output=True,
                          text=True, timeout=120, env=env)
    err = proc.stderr.strip()
    assert proc.returncode == 2, (proc.returncode, proc.stdout, err)
    assert "Traceback" not in err and "Traceback" not in proc.stdout, err
    last = err.splitlines()[-1]
    assert last.startswith(f"{exe}: error: ") and why in last, err
    # the only other lines are the node's own log (a failed autostart configure logs its cause)
    assert all(line.startswith("[") for line in err.splitlines()[:-1]), err
