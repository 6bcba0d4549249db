"""``optimizer.solver.solve_memo``: a solve that drew nothing from its generator is reused, and
the labels with the memo are those without it, bit for bit.

The independent computation is the same call outside the memo (or ``label_object`` with
``reuse_solves=False``): every reused result must equal it array by array."""

from __future__ import annotations

import json
from dataclasses import fields, replace

import numpy as np
import pytest

from tmd_torque.data import split
from tmd_torque.data.labels import LabelConfig, label_object
from tmd_torque.optimizer import fg_max as fgm
from tmd_torque.optimizer import solver
from tmd_torque.optimizer.model import GraspProblem, gravity_wrench
from tmd_torque.optimizer.solver import Solution, SolverOptions, solve, solve_memo

#: a cup (procedural index 11): a few grasps from few candidates (test_labels_reuse_closing's)
CFG = LabelConfig(seed=0, n_candidates=24, labels_per_grasp=2, fg_max_solves=4)


def _box_problem() -> tuple[GraspProblem, np.ndarray]:
    """A synthetic precision grasp (``optimizer.synthetic``, seed 0) whose searches, with and
    without the torque limits, certify from the starts, without CMA-ES."""
    from tmd_torque.optimizer.synthetic import object_set, random_gravity_dir, synthetic_grasp

    rng = np.random.default_rng(0)
    prob = synthetic_grasp(rng, object_set()[0], "precision")
    return prob, random_gravity_dir(rng)


def _same(a: Solution, b: Solution) -> None:
    for f in fields(Solution):
        if f.name == "wall_time_s":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), f.name
        else:
            assert x == y or (x != x and y != y), f.name


def _without_times(arrays: dict) -> dict:
    out = dict(arrays)
    summary = json.loads(str(out["summary_json"]))
    summary.pop("times")
    out["summary_json"] = np.array(json.dumps(summary, sort_keys=True))
    return out


def test_problem_digest_sees_every_field():
    prob, _ = _box_problem()
    d = prob.digest
    assert d == _box_problem()[0].digest
    assert prob.with_limits().digest != d
    assert prob.with_gaps(np.full(prob.n_contacts, 1e-4)).digest != d
    assert prob.with_joint_stiffness(5.0).digest != d
    assert replace(prob, mu=np.full(prob.n_contacts, 0.5)).digest != d  # per contact
    assert replace(prob, mu=0.8).digest != d
    assert replace(prob, k_n_per_m=999.0).digest != d
    from tmd_torque.optimizer.model import DisplacementBounds

    bv = prob.with_displacement_bounds(DisplacementBounds(dv_max_m=0.01)).digest
    bw = prob.with_displacement_bounds(DisplacementBounds(dw_max_rad=0.01)).digest
    assert len({d, bv, bw}) == 3
    assert prob.with_displacement_bounds(DisplacementBounds(dv_max_m=0.01)).digest == bv


def test_a_generator_free_solve_is_reused_for_another_generator():
    prob, g = _box_problem()
    w = gravity_wrench(1.0, g)
    ref = solve(prob, w, np.random.default_rng(1))
    with solve_memo():
        rng = np.random.default_rng(1)
        s0 = rng.bit_generator.state
        first = solve(prob, w, rng)
        assert first.status == "optimal" and first.stopped_by == "certified"
        assert rng.bit_generator.state == s0, "this search should need no CMA-ES"
        other = np.random.default_rng(99)
        s1 = other.bit_generator.state
        again = solve(prob, w, other)
        assert again is first and other.bit_generator.state == s1
        # an unlimited search without the rescue that ended optimal stands for the rescue too
        u = solve(prob.with_limits(), w, rng, replace(SolverOptions(), rescue_fraction=None))
        assert u.status == "optimal" and rng.bit_generator.state == s0
        assert solve(prob.with_limits(), w, other) is u
        # another load, options or start: no reuse
        assert solve(prob, gravity_wrench(2.0, g), other) is not first
        assert solve(prob, w, other, popsize=13) is not first
        assert solve(prob, w, other, initial_dq=[np.full(prob.n_joints, 1e-3)]) is not first
        # a time budget: never kept
        assert solve(prob, w, other, max_time_s=100.0) is not first
    assert solver._MEMO is None
    _same(first, ref)
    _same(u, solve(prob.with_limits(), w, np.random.default_rng(5)))


def test_a_solve_that_drew_from_its_generator_is_not_reused(monkeypatch):
    prob, g = _box_problem()
    w = gravity_wrench(1.0, g)
    calls = []
    body = solver._solve

    def drawing(problem, w, rng, opts, hints, t0):
        calls.append(1)
        rng.standard_normal()   # as CMA-ES does
        return body(problem, w, rng, opts, hints, t0)

    monkeypatch.setattr(solver, "_solve", drawing)
    with solve_memo():
        solve(prob, w, np.random.default_rng(1))
        n_first = len(calls)   # the normalized search calls solve once more inside
        solve(prob, w, np.random.default_rng(2))
    assert n_first >= 1 and len(calls) == 2 * n_first


def test_rigid_fg_max_is_kept_only_inside_the_memo():
    prob, g = _box_problem()
    ref = fgm.rigid_fg_max(prob, g)
    with solve_memo():
        assert fgm.rigid_fg_max(prob, g) == ref
        assert any(k[0] == "rigid_fg_max" for k in solver._MEMO if isinstance(k[0], str))
    assert solver._MEMO is None


@pytest.mark.parametrize("cfg", [CFG, replace(CFG, solver_certify_rtol=1e-3),
                                 replace(CFG, displacement_bounds=(0.3, 0.01, 0.2))],
                         ids=["default", "certify_rtol", "displacement_bounds"])
def test_labels_with_the_memo_are_the_labels_without_it(cfg):
    entry = split.procedural_entry(11)
    a, sa = label_object(entry, cfg)
    b, sb = label_object(entry, cfg, reuse_solves=False)
    assert sa["n_labels"] >= 1
    a, b = _without_times(a), _without_times(b)
    assert sorted(a) == sorted(b)
    for k in a:
        x, y = np.asarray(a[k]), np.asarray(b[k])
        assert x.dtype == y.dtype and x.shape == y.shape and x.tobytes() == y.tobytes(), k


def test_certify_rtol_is_recorded_only_when_set_and_checked():
    assert "solver_certify_rtol" not in CFG.to_dict()
    cfg = replace(CFG, solver_certify_rtol=1e-3)
    assert cfg.to_dict()["solver_certify_rtol"] == 1e-3
    assert LabelConfig.from_dict(cfg.to_dict()) == cfg
    for bad in (0.0, -1e-3, 0.5, True, "1e-3"):
        with pytest.raises(ValueError, match="solver_certify_rtol"):
            LabelConfig(solver_certify_rtol=bad)
