"""The standard ROS 2 workspace: this repository cloned as ws/src/tmd_torque and built with a plain
`colcon build` from ws/ (docs/INSTALL.md, install path 2), here with the PyPI-wheel toolchain as the
underlay (the venv is the ament prefix, as /opt/ros/jazzy is with apt). colcon must find all
three packages of the repository (colcon.pkg keeps it from stopping at the root package.xml),
build them, and the result must work from the workspace alone: the messages serialize, the
ament index points into ws/install, the console scripts are where `ros2 run` looks."""

import json
import os
import re
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
VENV = Path(sys.prefix)
PACKAGES = {
    "tmd_torque": "src/tmd_torque/ros_package",
    "tmd_torque_msgs": "src/tmd_torque/msg_defs",
    "tf2_msgs": "src/tmd_torque/third_party/tf2_msgs",
}

pytestmark = [pytest.mark.slow, pytest.mark.ros]


def _clone_files(dest: Path) -> None:
    """What a clone of the working tree holds: tracked files and untracked, not ignored ones
    (symlinks kept as symlinks, as git checks them out)."""
    out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                         cwd=ROOT, capture_output=True, check=True)
    for rel in filter(None, out.stdout.decode().split("\0")):
        src = ROOT / rel
        if not src.is_symlink() and not src.exists():
            continue  # deleted in the working tree, not yet in the index
        target = dest / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if src.is_symlink():
            target.symlink_to(os.readlink(src))
        elif src.is_file():
            shutil.copy2(src, target)


def _underlay_env() -> dict[str, str]:
    """The environment of a user who sourced only the underlay and activated the venv: nothing of
    this checkout's own install/ (which scripts/tmd put on the paths). Activating the venv is all
    (``_activated``): its bin/activate sets AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH
    (scripts/venv_hook.sh), which the build needs."""
    keep = {k: v for k, v in os.environ.items()
            if k in ("HOME", "USER", "LANG", "LC_ALL", "TMPDIR", "TERM")}
    system_path = [p for p in os.environ.get("PATH", "/usr/bin:/bin").split(os.pathsep)
                   if str(ROOT) not in p and str(VENV) not in p]
    return {**keep, "PATH": os.pathsep.join(system_path), "PYTHONDONTWRITEBYTECODE": "1"}


def _activated(*cmd: str) -> list[str]:
    """``cmd`` run after ``source <venv>/bin/activate``, nothing else."""
    return ["bash", "-c", f'source "{VENV}/bin/activate" && exec "$@"', "bash", *cmd]


#: `colcon test` in the workspace runs this declared subset of ros_package/pytest.ini's (not ros,
#: not slow; `make test` runs the whole suite, `make colcon-test` the full colcon subset): a few
#: quick files, so that CI time does not double, run the way a build farm runs them.
COLCON_TEST_FILES = ("test/test_package_xml.py", "test/test_bounds.py",
                     "test/test_venv_activate.py")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs a git checkout to clone from")
    if not (VENV / "bin" / "colcon").exists():
        pytest.skip("colcon is not installed in this environment")
    if "tmd_torque" not in (VENV / "bin" / "activate").read_text():
        pytest.fail(f"{VENV}/bin/activate lacks scripts/venv_hook.sh's block: run scripts/setup.sh")
    ws = tmp_path_factory.mktemp("ws")
    _clone_files(ws / "src" / "tmd_torque")
    env = _underlay_env()
    listed = subprocess.run(_activated("colcon", "list"), cwd=ws, env=env, capture_output=True,
                            text=True, timeout=120)
    build = subprocess.run(_activated("colcon", "build", "--event-handlers", "console_direct-"),
                           cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    return ws, env, listed, build


def test_plain_colcon_list_finds_every_package_of_the_repository(workspace):
    _, _, listed, _ = workspace
    assert listed.returncode == 0, listed.stderr
    found = {}
    for line in listed.stdout.splitlines():
        name, path, build_type = line.split("\t")
        found[name] = (path, build_type)
    assert found == {
        "tmd_torque": (PACKAGES["tmd_torque"], "(ros.ament_python)"),
        "tmd_torque_msgs": (PACKAGES["tmd_torque_msgs"], "(ros.ament_cmake)"),
        "tf2_msgs": (PACKAGES["tf2_msgs"], "(ros.ament_cmake)"),
    }


def test_plain_colcon_build_builds_all_packages(workspace):
    ws, _, _, build = workspace
    assert build.returncode == 0, build.stdout[-4000:] + build.stderr[-4000:]
    assert "3 packages finished" in build.stdout, build.stdout[-2000:]
    lib = ws / "install" / "tmd_torque" / "lib" / "tmd_torque"
    scripts = {p.name for p in lib.iterdir()}
    assert {"sim_bridge", "impedance_setpoint", "torque_predictor", "voxelizer",
            "state_publisher", "tmd-torque", "bringup"} <= scripts
    share = ws / "install" / "tmd_torque" / "share" / "tmd_torque"
    assert {p.name for p in (share / "config").iterdir()} == {
        p.name for p in (ROOT / "config").glob("*.yaml")}
    assert (share / "launch" / "tmd_torque.launch.py").is_file()


def test_colcon_test_runs_the_tests_and_test_result_reports_them(workspace):
    """`colcon test` in the workspace runs tmd_torque's pytest suite (ros_package/test, the subset
    of ros_package/pytest.ini; here ``COLCON_TEST_FILES``) and `colcon test-result --verbose`
    reports it: tests counted, none failed (it exits non-zero on a failure)."""
    ws, env, _, build = workspace
    assert build.returncode == 0, build.stderr[-4000:]
    test = subprocess.run(
        _activated("bash", "-c", f'source "{ws}/install/setup.bash" && exec "$@"', "bash",
                   "colcon", "test", "--packages-select", "tmd_torque",
                   "--return-code-on-test-failure", "--event-handlers", "console_direct-",
                   "--pytest-args", *COLCON_TEST_FILES),
        cwd=ws, env=env, capture_output=True, text=True, timeout=900)
    assert test.returncode == 0, test.stdout[-4000:] + test.stderr[-3000:]
    result = subprocess.run(_activated("colcon", "test-result", "--verbose"), cwd=ws, env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-4000:]
    summary = re.search(r"Summary: (\d+) tests?, (\d+) errors?, (\d+) failures?, (\d+) skipped",
                        result.stdout)
    assert summary, result.stdout[-2000:]
    tests, errors, failures, _ = map(int, summary.groups())
    assert tests >= 20 and errors == 0 and failures == 0, result.stdout[-2000:]
    xml = (ws / "build" / "tmd_torque" / "pytest.xml").read_text()
    assert "test_package_xml" in xml and "test_bounds" in xml


def test_the_workspace_alone_runs_the_package(workspace, tmp_path):
    ws, env, _, build = workspace
    assert build.returncode == 0, build.stderr[-4000:]
    probe = textwrap.dedent("""
        import json
        import tmd_torque
        from ament_index_python.packages import get_package_prefix
        from geometry_msgs.msg import TransformStamped
        from rclpy.serialization import deserialize_message, serialize_message
        from tf2_msgs.msg import TFMessage
        from tmd_torque_msgs.msg import JointTorques
        tf = TFMessage(transforms=[TransformStamped(child_frame_id="palm")])
        tf = deserialize_message(serialize_message(tf), TFMessage)
        jt = deserialize_message(serialize_message(JointTorques(effort_nm=[1.5])), JointTorques)
        prefixes = {p: get_package_prefix(p) for p in ("tmd_torque", "tmd_torque_msgs", "tf2_msgs")}
        print(json.dumps({"module": tmd_torque.__file__, "child": tf.transforms[0].child_frame_id,
                          "tau": list(jt.effort_nm), **prefixes}))
        """)
    out = subprocess.run(_activated("bash", "-c", f'source "{ws}/install/setup.bash" && '
                                    'python -c "$0"', probe),
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["child"] == "palm" and got["tau"] == [1.5]
    for pkg in ("tmd_torque", "tmd_torque_msgs", "tf2_msgs"):
        assert got[pkg] == str(ws / "install" / pkg)
    assert got["module"].startswith(str(ws / "install" / "tmd_torque"))
    help_out = subprocess.run(
        _activated("bash", "-c", f'source "{ws}/install/setup.bash" && '
                   f'"{ws}/install/tmd_torque/lib/tmd_torque/tmd-torque" --help'),
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert help_out.returncode == 0 and "usage" in help_out.stdout.lower(), help_out.stderr


@pytest.mark.parametrize("own_prefix", [False, True])
def test_tf2_msgs_builds_nothing_where_an_underlay_provides_it(tmp_path, own_prefix):
    """third_party/tf2_msgs against an underlay that has tf2_msgs (this checkout's own build
    stands in for /opt/ros/jazzy): configure reports it and nothing is installed. Its own
    earlier install (a rebuild in a sourced workspace) does not count as an underlay."""
    provided = ROOT / "install" / "tf2_msgs"
    if not (provided / "share" / "tf2_msgs" / "cmake").is_dir() or shutil.which("cmake") is None:
        pytest.skip("needs cmake and this checkout's install/tf2_msgs (scripts/setup.sh)")
    prefix = provided if own_prefix else tmp_path / "install"
    env = _underlay_env()
    configure = subprocess.run(
        _activated("cmake", "-S", str(ROOT / "third_party" / "tf2_msgs"),
                   "-B", str(tmp_path / "build"), f"-DCMAKE_INSTALL_PREFIX={prefix}",
                   f"-DCMAKE_PREFIX_PATH={VENV};{provided}",
                   f"-DPython3_EXECUTABLE={sys.executable}", "-DBUILD_TESTING=OFF"),
        env=env, capture_output=True, text=True, timeout=600)
    assert configure.returncode == 0, configure.stdout[-3000:] + configure.stderr[-3000:]
    skipped = "tf2_msgs is provided by" in configure.stdout
    assert skipped is not own_prefix, configure.stdout[-3000:]
    if not own_prefix:
        install = subprocess.run(_activated("cmake", "--install", str(tmp_path / "build")), env=env,
                                 capture_output=True, text=True, timeout=300)
        assert install.returncode == 0, install.stderr[-3000:]
        assert not prefix.exists() or not any(prefix.rglob("*"))
