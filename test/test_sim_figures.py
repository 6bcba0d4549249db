"""tmd_torque.sim.figures. The grasp picture: a PNG with the object, links, boxes and finger
forces, drawn on its own Agg canvas, so that the library never switches the process's
matplotlib backend or loads pyplot (checked in a fresh interpreter that chose another backend
first). The evaluation's Fig. 5 / Fig. 7 densities show every source present."""

import subprocess
import sys
import textwrap

import pytest
from eval_docs import synthetic_doc

from tmd_torque.sim import figures

pytest.importorskip("matplotlib")

SCRIPT = textwrap.dedent("""
    import sys
    import matplotlib
    matplotlib.use("svg")
    import numpy as np
    from tmd_torque.sim.figures import FingerForce, save_grasp_figure
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0], [0, 0, 0.05]], dtype=float)
    f = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    box = [[x, y, z] for x in (0.0, 0.02) for y in (0.0, 0.02) for z in (0.1, 0.12)]
    out = save_grasp_figure(sys.argv[1], vertices_world_m=v, faces=f,
                            segments_world_m=[((0, 0, 0.1), (0.02, 0.0, 0.06))],
                            boxes_world_m=[box],
                            forces=[FingerForce("f1", (0.01, 0.0, 0.03), (0.0, 1.5, 0.0))],
                            title="test")
    print(out, matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
""")


def test_the_figure_is_written_and_the_backend_left_alone(tmp_path):
    path = tmp_path / "grasp.png"
    out = subprocess.run([sys.executable, "-c", SCRIPT, str(path)], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    written, backend, pyplot_loaded = out.stdout.split()
    assert written == str(path) and backend == "svg" and pyplot_loaded == "False"
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_plots_show_every_source_present(tmp_path):
    from matplotlib.figure import Figure

    saved = []
    real = figures._save_fig

    def spy(fig, path):
        saved.append([t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()])
        assert isinstance(fig, Figure)
        return real(fig, path)

    doc = synthetic_doc()
    try:
        figures._save_fig = spy
        paths = figures.evaluation_plots(doc, tmp_path)
    finally:
        figures._save_fig = real
    assert [p.name for p in paths] == ["fig5_fprime_minus_fg.png", "fig7_translation_rotation.png"]
    assert all(p.read_bytes()[:4] == b"\x89PNG" for p in paths)
    assert saved[0] == ["s1 (n=3)", "s2 (n=2)"]
    assert saved[1] == ["s1 (n=3)", "s2 (n=1)", "s1 (n=3)", "s2 (n=1)"]
