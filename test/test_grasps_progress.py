"""`grasps sample` shows a progress bar with the rate and the time left: the sampler reports each
finished candidate, the CLI turns that into a tqdm bar on a terminal (and stays silent with
--no-progress or off a terminal)."""

import argparse
import io
import re

import numpy as np
import pytest

from tmd_torque.grasps import cli
from tmd_torque.grasps.sampler import SamplerConfig, sample_candidates
from tmd_torque.objects import load_object


def test_the_sampler_reports_every_candidate():
    calls = []
    obj = load_object("sphere:0.035", rng=np.random.default_rng(0))
    sample_candidates(obj, np.random.default_rng(1), SamplerConfig(n_candidates=5),
                      progress=lambda done, total: calls.append((done, total)))
    assert calls == [(k, 5) for k in range(1, 6)]


class _Terminal(io.StringIO):
    def isatty(self):
        return True


def _sample(tmp_path, *extra):
    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["grasps", "sample", "sphere:0.035", "-o", str(tmp_path / "g.json"),
                              "--candidates", "6", *extra])
    return args.func(args)


def test_cli_bar_shows_count_rate_and_eta_on_a_terminal(tmp_path, monkeypatch):
    pytest.importorskip("tqdm")
    err = _Terminal()
    monkeypatch.setattr("sys.stderr", err)
    assert _sample(tmp_path) in (0, 1)
    text = err.getvalue()
    assert "grasp candidates" in text and "6/6" in text
    # tqdm's [elapsed<remaining, rate]
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d, +[\d.]+(s/cand|cand/s)\]", text), text[-500:]


def test_cli_no_bar_with_no_progress_or_off_a_terminal(tmp_path, monkeypatch):
    err = _Terminal()
    monkeypatch.setattr("sys.stderr", err)
    _sample(tmp_path, "--no-progress")
    assert "grasp candidates" not in err.getvalue()
    plain = io.StringIO()
    monkeypatch.setattr("sys.stderr", plain)
    _sample(tmp_path)
    assert "grasp candidates" not in plain.getvalue()
