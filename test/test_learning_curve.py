"""bench/learning_curve.py: the power-law fit against exact synthetic curves, and the table it
prints from run folders' cards."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "learning_curve", Path(__file__).resolve().parent.parent / "bench" / "learning_curve.py")
lc = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lc)


def test_fit_recovers_an_exact_power_law_and_inverts_it():
    n = np.array([3000.0, 7000.0, 14000.0])
    a, b = lc.fit_power_law(n, 2.5 * n ** -0.31)
    assert a == pytest.approx(2.5, rel=1e-9) and b == pytest.approx(0.31, rel=1e-9)
    assert lc.n_for(a, b, 2.5 * 50000.0 ** -0.31) == pytest.approx(50000.0, rel=1e-6)
    assert lc.n_for(1.0, 0.0, 0.5) == float("inf")
    for bad in (([1000.0], [0.1]), ([1000.0, 1000.0], [0.1, 0.2]), ([1000.0, 2000.0], [0.1, 0.0])):
        with pytest.raises(ValueError):
            lc.fit_power_law(*bad)


def test_main_reads_the_cards(tmp_path, capsys):
    runs = []
    for k, (n, e) in enumerate(((4000, 0.13), (8000, 0.115), (16000, 0.102))):
        d = tmp_path / f"r{k}"
        d.mkdir()
        (d / "best.json").write_text(json.dumps({
            "trained_on": {"n_train_grids": n}, "train_config": {"seed": 0,
                                                                 "train_fraction": n / 16000},
            "val_exact": {"mae_nm": e}, "val_observed": {"mae_nm": e * 1.05}}))
        runs.append(str(d))
    assert lc.main(runs[::-1] + ["--plot", str(tmp_path / "lc.png")]) == 0
    out = capsys.readouterr().out
    assert out.index("| 4000 |") < out.index("| 16000 |")  # sorted by n
    assert "exact: MAE = " in out and "observed: MAE = " in out
    assert (tmp_path / "lc.png").stat().st_size > 1000
