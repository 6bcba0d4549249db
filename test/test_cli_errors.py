"""Every error of the ``tmd-torque`` command line is one line on stderr with a non-zero exit,
never a traceback (issue 12): grasp files whose ``meta`` nests 50 000 lists, a directory where
a file is expected."""

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tmd_torque import bounds
from tmd_torque.cli import main
from tmd_torque.grasps.format import load_grasps

GRASPS_BOX = Path(__file__).parent / "data" / "grasps_box.json"


def _nested_file(tmp_path, depth):
    doc = json.loads(GRASPS_BOX.read_text())
    doc["grasps"][0]["meta"] = {"x": "@@"}
    path = tmp_path / f"nested{depth}.json"
    path.write_text(json.dumps(doc).replace('"@@"', "[" * depth + "]" * depth))
    return path


def _one_line_error(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1 and err[0].startswith("tmd-torque: error:"), err
    assert "Traceback" not in err[0]
    return err[0]


@pytest.mark.parametrize("depth", [50_000, bounds.JSON_DEPTH_MAX + 5])
def test_nested_meta_is_a_one_line_error(tmp_path, capsys, depth):
    path = _nested_file(tmp_path, depth)
    with pytest.raises(ValueError, match="nest"):
        load_grasps(path)
    assert "nest" in _one_line_error(capsys, ["grasps", "info", str(path)])
    assert "nest" in _one_line_error(capsys, ["optimize", str(path), "--f-g", "1", "--json"])


def test_meta_within_the_depth_bound_loads(tmp_path):
    path = _nested_file(tmp_path, bounds.JSON_DEPTH_MAX - 2)
    assert len(load_grasps(path)) >= 1


def test_hand_export_to_a_directory(tmp_path, capsys):
    line = _one_line_error(capsys, ["hand", "export", "--format", "urdf", "-o", str(tmp_path)])
    assert "is a directory" in line
    assert list(tmp_path.iterdir()) == []


def test_grasps_sample_to_a_directory_fails_before_sampling(tmp_path, capsys):
    line = _one_line_error(capsys, ["grasps", "sample", "box:0.06,0.08,0.16", "-o",
                                    str(tmp_path), "--candidates", "1"])
    assert "is a directory" in line


def test_grasps_info_on_a_directory(tmp_path, capsys):
    assert "is a directory" in _one_line_error(capsys, ["grasps", "info", str(tmp_path)])


def test_grasp_file_over_the_size_bound(tmp_path, capsys, monkeypatch):
    path = tmp_path / "big.json"
    path.write_text(GRASPS_BOX.read_text() + " " * 2000)
    monkeypatch.setattr("tmd_torque.grasps.format.GRASP_FILE_BYTES_MAX", 1000)
    assert "larger than" in _one_line_error(capsys, ["grasps", "info", str(path)])


def test_the_installed_command_prints_no_traceback(tmp_path):
    """The same through the console entry point, as a user runs it."""
    path = _nested_file(tmp_path, 50_000)
    proc = subprocess.run([sys.executable, "-m", "tmd_torque.cli", "grasps", "info", str(path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_hand_export_to_a_fifo_is_a_one_line_error_and_keeps_the_fifo(tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    line = _one_line_error(capsys, ["hand", "export", "--format", "urdf", "-o", str(fifo)])
    assert "FIFO, not a regular file" in line
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert [x.name for x in tmp_path.iterdir()] == ["pipe"]


@pytest.mark.parametrize("argv", [
    ["sim", "run", str(GRASPS_BOX), "--torques", "baseline_scaled", "--f-g", "1e300"],
    ["sim", "sweep", str(GRASPS_BOX), "--torques", "baseline_scaled", "--f-g", "5",
     "--step", "1e300"],
    ["network", "predict", str(GRASPS_BOX), "--f-g", "1e300"],
    ["optimize", str(GRASPS_BOX), "--f-g", "1e300"],
    ["optimize", str(GRASPS_BOX), "--f-g", "5", "--wrench", "0", "0", "2e3", "0", "0", "0"],
])
def test_a_force_outside_the_bounds_is_a_one_line_refusal(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code != 0
    err = [ln for ln in capsys.readouterr().err.strip().splitlines() if "error" in ln]
    assert len(err) == 1 and "outside [0, 1000] N" in err[0], err


def test_an_external_torque_beyond_its_bound_is_a_one_line_refusal(capsys):
    line = _one_line_error(capsys, ["optimize", str(GRASPS_BOX), "--f-g", "5",
                                    "--wrench", "0", "0", "0", "300", "0", "0"])
    assert "wrench torque |tau|" in line and "outside [0, 250] N m" in line


def test_grasps_sample_with_unknown_grasp_types_fails_before_sampling(tmp_path, capsys):
    out = tmp_path / "g.json"
    line = _one_line_error(capsys, ["grasps", "sample", "box:0.06,0.08,0.16", "-o", str(out),
                                    "--candidates", "1", "--grasp-types", "pinch+power"])
    assert "grasp_types" in line
    assert not out.exists()
