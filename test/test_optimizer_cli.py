"""``optimize`` / ``fg-max`` commands and problem_from_grasp on sampled grasps of a real object."""

import argparse
import json

import numpy as np
import pytest

from tmd_torque.optimizer import cli


@pytest.fixture(scope="module")
def grasp_file(tmp_path_factory):
    from tmd_torque.grasps.format import save_grasps
    from tmd_torque.grasps.sampler import sample_grasps
    from tmd_torque.objects import load_object

    rng = np.random.default_rng(0)
    obj = load_object("sphere:0.04", rng=rng)
    grasps = sample_grasps(obj, rng, n_candidates=16)
    if not grasps:
        pytest.skip("sampler found no grasp")
    path = tmp_path_factory.mktemp("g") / "grasps.json"
    save_grasps(path, grasps)
    return path, len(grasps)


def run(argv):
    p = argparse.ArgumentParser()
    cli.add_parser(p.add_subparsers(dest="command", required=True))
    args = p.parse_args(argv)
    return args.func(args)


def test_problem_from_grasp_matches_contacts(grasp_file):
    from tmd_torque.grasps.contacts import grasp_contacts
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.hand.description import TAU_MAX_NM

    g = load_grasps(grasp_file[0])[0]
    pb, g_dir = problem_from_grasp(g)
    c = grasp_contacts(g)
    np.testing.assert_allclose(pb.J_hand, c.J_hand)
    np.testing.assert_allclose(pb.tau_max_nm, TAU_MAX_NM)
    assert pb.n_joints == 12 and np.linalg.norm(g_dir) == pytest.approx(1.0)


def test_optimize_and_fg_max_json(grasp_file, capsys):
    path, n = grasp_file
    for i in range(n):
        rc = run(["optimize", str(path), "--f-g", "2.0", "--index", str(i), "--json"])
        out = json.loads(capsys.readouterr().out)
        assert out["status"] in ("optimal", "infeasible") and rc == (out["status"] != "optimal")
        if out["status"] == "optimal":
            assert out["residual_force_n"] < 1e-6 and out["torque_margin_nm"] >= 0
            assert len(out["tau_nm"]) == 12
            assert out["objective"] >= out["convex_objective"] * (1 - 1e-6)
        else:
            assert out["reason"] in ("wrench_not_resistible", "torque_limits", "no_contacts")
    assert run(["fg-max", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["f_g_max_n"] is None or out["f_g_max_n"] >= 0
    if out["f_g_max_n"] is not None and out["rigid_bound_n"] is not None:
        assert out["f_g_max_n"] <= out["upper_bound_n"] <= out["rigid_bound_n"] * (1 + 1e-9)
        assert out["rigid_upper_n"] == out["rigid_bound_n"]


def test_bad_input(grasp_file, tmp_path):
    with pytest.raises(FileNotFoundError):
        run(["optimize", str(tmp_path / "missing.json"), "--f-g", "1"])
    with pytest.raises(ValueError):
        run(["optimize", str(grasp_file[0]), "--f-g", "1", "--index", "999"])
    with pytest.raises(SystemExit):  # refused by argparse (bounds.force_arg): one line, exit 2
        run(["optimize", str(grasp_file[0]), "--f-g", "-1"])


def test_problem_from_grasp_friction_is_the_simulated_one_times_the_factor(grasp_file):
    """mu_i = 0.8 x the friction MuJoCo uses for the geom of contact i's link."""
    import mujoco

    from tmd_torque.grasps.contacts import grasp_contacts
    from tmd_torque.grasps.format import load_grasps
    from tmd_torque.grasps.problem import problem_from_grasp
    from tmd_torque.hand.friction import FRICTION_SAFETY_FACTOR
    from tmd_torque.hand.mjcf import hand_mjcf

    model = mujoco.MjModel.from_xml_string(hand_mjcf(mocap_base=False))
    kinds = set()
    for g in load_grasps(grasp_file[0]):
        c = grasp_contacts(g)
        pb, _ = problem_from_grasp(g)
        sim_mu = np.array([model.geom_friction[model.geom(f"{name}_col").id, 0]
                           for name in c.link_names])
        np.testing.assert_allclose(pb.mu_contacts, FRICTION_SAFETY_FACTOR * sim_mu, rtol=1e-12)
        kinds |= {round(float(m), 4) for m in sim_mu}
        one, _ = problem_from_grasp(g, mu=0.3)
        np.testing.assert_array_equal(one.mu_contacts, 0.3)
    assert FRICTION_SAFETY_FACTOR == 0.8 and 0.9 in kinds
    with pytest.raises(ValueError):
        problem_from_grasp(load_grasps(grasp_file[0])[0], friction_factor=1.5)
