"""Activating the virtual environment makes it the ament and CMake prefix (scripts/venv_hook.sh,
run by scripts/setup.sh): the block is appended once, and sourcing bin/activate sets
AMENT_PREFIX_PATH and CMAKE_PREFIX_PATH to the venv, keeps what was there and adds nothing twice.
(test_workspace builds a workspace with only bin/activate sourced.)"""

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HOOK = ROOT / "scripts" / "venv_hook.sh"


@pytest.fixture
def venv(tmp_path):
    """A copy of this environment's bin/activate (without the hook's block, if setup.sh put one
    there) in a venv-shaped folder of its own."""
    activate = Path(sys.prefix) / "bin" / "activate"
    if not activate.is_file():
        pytest.skip("not running in a virtual environment")
    (tmp_path / "venv" / "bin").mkdir(parents=True)
    text = re.sub(r"# >>> tmd_torque.*?# <<< tmd_torque <<<\n", "", activate.read_text(),
                  flags=re.S).replace(sys.prefix, str(tmp_path / "venv"))
    (tmp_path / "venv" / "bin" / "activate").write_text(text)
    return tmp_path / "venv"


def _hook(venv):
    subprocess.run(["bash", str(HOOK), str(venv)], check=True, timeout=30)


def _activated(venv, script: str, **env) -> list[str]:
    out = subprocess.run(["bash", "-c", f'source "{venv}/bin/activate"; {script}'],
                         env={"PATH": "/usr/bin:/bin", **env}, capture_output=True, text=True,
                         timeout=30, check=True)
    return out.stdout.split()


def test_activate_sets_the_prefixes_once(venv):
    _hook(venv)
    _hook(venv)  # idempotent
    text = (venv / "bin" / "activate").read_text()
    assert text.count(">>> tmd_torque") == 1 and text.count("<<< tmd_torque") == 1
    assert _activated(venv, 'echo "$AMENT_PREFIX_PATH $CMAKE_PREFIX_PATH"') == [str(venv)] * 2
    # kept and not doubled: an underlay already on the paths, a second activation
    got = _activated(venv, f'source "{venv}/bin/activate"; '
                           'echo "$AMENT_PREFIX_PATH $CMAKE_PREFIX_PATH"',
                     AMENT_PREFIX_PATH="/opt/under", CMAKE_PREFIX_PATH=f"/x:{venv}")
    assert got == [f"{venv}:/opt/under", f"/x:{venv}"]


def test_without_the_hook_activate_sets_neither(venv):
    """The venv's own activate does not (why the hook exists)."""
    assert _activated(venv, 'echo "[$AMENT_PREFIX_PATH] [$CMAKE_PREFIX_PATH]"') == ["[]", "[]"]


def test_the_hook_refuses_a_folder_without_activate(tmp_path):
    out = subprocess.run(["bash", str(HOOK), str(tmp_path)], capture_output=True, text=True,
                         timeout=30)
    assert out.returncode != 0 and "no " in out.stderr
    assert shutil.which("bash")
