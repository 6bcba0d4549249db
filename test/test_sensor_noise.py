"""tmd_torque.perception.noise: the sensor-noise model, against direct computations.

- level ``none`` is bit-identical to no noise (view, adapter inputs, evaluation configuration);
- the axial depth noise's standard deviation at two distances matches sigma_z(z) of Nguyen et
  al. (tolerance from the sample size);
- edge dropout drops only pixels next to a depth jump (edges found by a plain pixel loop);
- mask bleed is a dilation or erosion of the object mask by k pixels;
- every draw is deterministic per seed; a bad level name is a one-line error.
"""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from tmd_torque.perception.depth_view import render_point_cloud
from tmd_torque.perception.noise import LEVELS, SensorNoise, depth_image

NOMINAL = LEVELS["nominal"]


def _wall(z_m: float, half: float = 2.0) -> trimesh.Trimesh:
    """A square facing a camera at the origin that looks along +x, at distance ``z_m``."""
    v = np.array([[z_m, -half, -half], [z_m, half, -half], [z_m, half, half],
                  [z_m, -half, half]])
    return trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False)


def _view(mesh, w=120, h=90, **kw):
    return render_point_cloud(mesh, [0.0, 0.0, 0.0], [1.0, 0.0, 0.0], w, h, 40.0, **kw)


def test_none_is_bit_identical_and_levels_are_named():
    none = SensorNoise.from_level("none")
    assert not none.active and none == SensorNoise()
    view = _view(_wall(0.6))
    assert none.apply_to_view(view, np.random.default_rng(0)) is view
    q = np.linspace(-0.5, 0.5, 12)
    assert none.joint_angles(q, np.random.default_rng(0)) is not None
    assert np.array_equal(none.joint_angles(q, np.random.default_rng(0)), q)
    assert np.array_equal(none.pose_error(np.random.default_rng(0)), np.eye(4))
    assert set(LEVELS) == {"none", "nominal", "high"}
    assert all(LEVELS[k].level == k for k in LEVELS)
    with pytest.raises(ValueError, match=r"unknown sensor-noise level 'loud'; levels: "
                                         r"\['none', 'nominal', 'high'\]") as exc:
        SensorNoise.from_level("loud")
    assert "\n" not in str(exc.value)
    with pytest.raises(ValueError, match="edge_dropout_p"):
        SensorNoise(edge_dropout_p=1.5)


@pytest.mark.parametrize("z_m", [0.5, 1.5])
def test_axial_noise_std_matches_the_model_at_two_distances(z_m):
    """sigma_z(z) = 0.0012 + 0.0019 (z - 0.4)^2 m: 1.22 mm at 0.5 m, 3.50 mm at 1.5 m. On a
    wall facing the camera every pixel is at depth z; the sample std of n residuals has a
    standard error sigma / sqrt(2 (n - 1)); the test allows 5 of them."""
    noise = replace(NOMINAL, lateral_px=0.0, edge_dropout_p=0.0, mask_bleed_px=0)
    view = _view(_wall(z_m))
    z0 = depth_image(view)
    assert np.allclose(z0[np.isfinite(z0)], z_m)
    noisy = noise.apply_to_view(view, np.random.default_rng(3))
    res = depth_image(noisy)[np.isfinite(z0)] - z_m
    n = res.size
    sigma = 0.0012 + 0.0019 * (z_m - 0.4) ** 2
    assert noise.sigma_z_m(z_m) == pytest.approx(sigma)
    assert n == 120 * 90
    assert abs(np.std(res) - sigma) < 5 * sigma / math.sqrt(2 * (n - 1))
    assert abs(np.mean(res)) < 5 * sigma / math.sqrt(n)
    # the points move along their own pixel's ray (no lateral noise): same directions
    d0 = view.points_world_m / np.linalg.norm(view.points_world_m, axis=1, keepdims=True)
    d1 = noisy.points_world_m / np.linalg.norm(noisy.points_world_m, axis=1, keepdims=True)
    assert np.allclose(d0, d1, atol=1e-12)


def _box_scene():
    """A box 0.4 m in front of a wall at 0.8 m: depth jumps of 0.4 m along the box's outline,
    no return beyond the wall's edge."""
    box = trimesh.creation.box(extents=[0.1, 0.12, 0.1])
    box.apply_translation([0.45, 0.02, 0.0])
    return _view(trimesh.util.concatenate([box, _wall(0.8, half=0.25)]), w=80, h=60)


def _edges_by_loop(z, jump):
    h, w = z.shape
    out = np.zeros((h, w), dtype=bool)
    for r in range(h):
        for c in range(w):
            if not np.isfinite(z[r, c]):
                continue
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    if not (0 <= rr < h and 0 <= cc < w) or not (dr or dc):
                        continue                    # outside the image: no neighbour
                    nb = z[rr, cc]
                    if not np.isfinite(nb) or abs(nb - z[r, c]) > jump:
                        out[r, c] = True
    return out


def test_edge_dropout_only_next_to_depth_jumps():
    view = _box_scene()
    z = depth_image(view)
    edges = _edges_by_loop(z, NOMINAL.edge_jump_m)
    assert np.array_equal(NOMINAL.edge_pixels(view), edges)
    assert 50 < edges.sum() < 0.5 * np.isfinite(z).sum()
    only_drop = replace(SensorNoise(), level="t", edge_dropout_p=1.0)
    kept = depth_image(only_drop.apply_to_view(view, np.random.default_rng(0)))
    assert np.array_equal(np.isfinite(kept), np.isfinite(z) & ~edges)   # p = 1: every edge
    half = replace(only_drop, edge_dropout_p=0.5)
    kept = np.isfinite(depth_image(half.apply_to_view(view, np.random.default_rng(1))))
    dropped = np.isfinite(z) & ~kept
    assert not np.any(dropped & ~edges)                                 # only edge pixels
    n_e = edges.sum()
    assert abs(dropped.sum() / n_e - 0.5) < 5 * math.sqrt(0.25 / n_e)
    # the depths of the kept pixels are unchanged (no other noise in this level)
    assert np.array_equal(depth_image(half.apply_to_view(view, np.random.default_rng(1)))[kept],
                          z[kept])


def test_lateral_noise_moves_only_edge_pixels():
    view = _box_scene()
    lat = replace(SensorNoise(), level="t", lateral_px=0.8)
    out = lat.apply_to_view(view, np.random.default_rng(4))
    assert np.array_equal(out.pixel_rc, view.pixel_rc)
    moved = np.any(out.points_world_m != view.points_world_m, axis=1)
    edges = lat.edge_pixels(view)[view.pixel_rc[:, 0], view.pixel_rc[:, 1]]
    assert np.array_equal(moved, edges)
    # same camera-frame depth, the ray turned by ~0.8 px: |dx| ~ z 0.8 / f
    R, cam = view.R_world_camera, view.camera_pos_world_m
    assert np.allclose((out.points_world_m - cam) @ R[:, 2], (view.points_world_m - cam)
                       @ R[:, 2], atol=1e-12)
    dx = np.linalg.norm(out.points_world_m - view.points_world_m, axis=1)[edges]
    z = ((view.points_world_m - cam) @ R[:, 2])[edges]
    rms_px = np.sqrt(np.mean((dx / z * view.focal_px) ** 2) / 2)
    assert abs(rms_px - 0.8) < 5 * 0.8 / math.sqrt(2 * 2 * edges.sum())


def test_mask_bleed_dilates_or_erodes_the_object_mask_by_k_pixels():
    view = _box_scene()
    # the box is the object, the wall plays the table
    is_box = (view.points_world_m[:, 0] < 0.6)
    view = replace(view, on_table=~is_box)
    mask = np.zeros((view.height, view.width), dtype=bool)
    mask[view.pixel_rc[is_box, 0], view.pixel_rc[is_box, 1]] = True
    hit = np.isfinite(depth_image(view))

    def grow(m):  # 8-connected dilation by one pixel, by hand
        p = np.pad(m, 1)
        return np.any([p[1 + a:1 + a + m.shape[0], 1 + b:1 + b + m.shape[1]]
                       for a in (-1, 0, 1) for b in (-1, 0, 1)], axis=0)

    bleed = replace(SensorNoise(), level="t", mask_bleed_px=1)
    seen = set()
    for seed in range(12):
        rng = np.random.default_rng(seed)
        k = int(np.random.default_rng(seed).integers(-1, 2))
        out = bleed.apply_to_view(view, rng)
        got = np.zeros_like(mask)
        got[out.pixel_rc[~out.on_table, 0], out.pixel_rc[~out.on_table, 1]] = True
        want = {0: mask, 1: grow(mask) & hit, -1: ~grow(~mask) & hit}[k]
        assert np.array_equal(got, want), k
        assert np.array_equal(out.points_world_m, view.points_world_m)  # only the labels
        seen.add(k)
    assert seen == {-1, 0, 1}


def test_draws_are_deterministic_per_seed():
    view = _box_scene()
    a = NOMINAL.apply_to_view(view, SensorNoise.generators((0, 5))["depth"])
    b = NOMINAL.apply_to_view(view, SensorNoise.generators((0, 5))["depth"])
    c = NOMINAL.apply_to_view(view, SensorNoise.generators((0, 6))["depth"])
    assert np.array_equal(a.points_world_m, b.points_world_m)
    assert np.array_equal(a.on_table, b.on_table)
    assert a.points_world_m.shape != c.points_world_m.shape \
        or not np.array_equal(a.points_world_m, c.points_world_m)
    g = SensorNoise.generators((0, 5))
    assert np.array_equal(g["joints"].normal(size=3),
                          np.random.default_rng([0, 5, 2, 1]).normal(size=3))


def test_pose_and_joint_noise_have_the_levels_sigmas():
    rng = np.random.default_rng(0)
    dq = np.array([NOMINAL.joint_angles(np.zeros(12), rng) for _ in range(400)])
    n = dq.size
    assert abs(np.degrees(dq.std()) - 0.5) < 5 * 0.5 / math.sqrt(2 * n)
    from scipy.spatial.transform import Rotation

    dts = [NOMINAL.pose_error(rng) for _ in range(2000)]
    t = np.array([d[:3, 3] for d in dts])
    r = np.degrees(np.array([Rotation.from_matrix(d[:3, :3]).as_rotvec() for d in dts]))
    assert abs(t.std() - 0.002) < 5 * 0.002 / math.sqrt(2 * t.size)
    assert abs(r.std() - 0.6) < 5 * 0.6 / math.sqrt(2 * r.size)
    for d in dts[:5]:
        assert np.allclose(d[:3, :3] @ d[:3, :3].T, np.eye(3))


def _closed_box():
    mesh = trimesh.creation.box(extents=[0.06, 0.06, 0.1])
    mesh.apply_translation([0.0, 0.0, 0.05])
    obj = SimpleNamespace(mesh=mesh, spec="box:test", name="box")
    return SimpleNamespace(obj=obj, grasp=SimpleNamespace(meta={"object_id": "box-test"}),
                           q_closed_rad=np.linspace(0.1, 0.6, 12),
                           # the box's centre at the grid's centre (0.01, 0, 0.263) m
                           p_object_hand_m=np.array([-0.01, 0.0, -0.213]),
                           quat_xyzw_object_hand=np.array([0.0, 0.0, 0.0, 1.0]))


@pytest.mark.parametrize("sdf", ["exact", "observed"])
def test_adapter_perturbs_only_perceiving_sources(sdf):
    """The network-like source (needs a grid) gets q' = q + the seeded joint draws and the
    pose dT T_hand_object; ``none`` gives the exact inputs bit for bit; a source without a grid
    (the optimizer's kind) is never perturbed."""
    from tmd_torque.torques.adapter import PredictorSource, T_hand_object
    from tmd_torque.torques.protocol import Predictor

    closed = _closed_box()
    fn = lambda inp: np.zeros(12)  # noqa: E731
    net = PredictorSource(Predictor("net", fn, needs_hand_pose=True, needs_grid=True), sdf=sdf)
    clean = net.prediction_input(closed, 3.0)
    net.set_sensor_noise(LEVELS["none"], (0, 4))
    same = net.prediction_input(closed, 3.0)
    for k in ("q_rad", "p_object_hand_m", "quat_xyzw_object_hand", "sdf"):
        assert np.array_equal(getattr(same, k), getattr(clean, k)), k
    net.set_sensor_noise(NOMINAL, (0, 4))
    noisy = net.prediction_input(closed, 3.0)
    again = net.prediction_input(closed, 3.0)
    assert np.array_equal(noisy.sdf, again.sdf) and np.array_equal(noisy.q_rad, again.q_rad)
    g = SensorNoise.generators((0, 4))
    assert np.array_equal(noisy.q_rad, closed.q_closed_rad + g["joints"].normal(
        0.0, math.radians(0.5), 12))
    dT = NOMINAL.pose_error(g["pose"])
    T = dT @ T_hand_object(closed.p_object_hand_m, closed.quat_xyzw_object_hand)
    assert np.allclose(np.linalg.inv(T)[:3, 3], noisy.p_object_hand_m, atol=1e-12)
    inside = clean.sdf < 0
    assert 0.01 < inside.mean() < 0.5                     # the box is in the grid
    diff = np.abs(noisy.sdf - clean.sdf)
    assert diff.max() > 1e-3                              # moved by a few mm ...
    assert np.median(diff[np.abs(clean.sdf) < 0.02]) < 0.01  # ... not replaced
    oracle = PredictorSource(Predictor("opt", fn, needs_hand_pose=True), sdf=None)
    oracle.set_sensor_noise(NOMINAL, (0, 4))
    o = oracle.prediction_input(closed, 3.0)
    assert np.array_equal(o.q_rad, closed.q_closed_rad) and o.sdf is None
    assert np.array_equal(o.p_object_hand_m, closed.p_object_hand_m)
    net.set_sensor_noise(None, ())
    back = net.prediction_input(closed, 3.0)
    assert np.array_equal(back.sdf, clean.sdf) and np.array_equal(back.q_rad, clean.q_rad)


def test_evaluation_config_records_the_level():
    from tmd_torque.sim.evaluate import EvalConfig

    assert EvalConfig(sensor_noise="none").to_dict() == EvalConfig().to_dict()
    assert "sensor_noise" not in EvalConfig().to_dict()   # results before the model resume
    d = EvalConfig(sensor_noise="nominal").to_dict()["sensor_noise"]
    assert d == NOMINAL.to_dict() and d["level"] == "nominal"
    with pytest.raises(ValueError, match="unknown sensor-noise level"):
        EvalConfig(sensor_noise="loud")


def test_cli_bad_level_is_one_line(capsys):
    import argparse

    from tmd_torque.sim import cli as sim_cli

    parser = argparse.ArgumentParser()
    sim_cli.add_parser(parser.add_subparsers(dest="command", required=True))
    with pytest.raises(SystemExit) as exc:
        parser.parse_args(["sim", "evaluate", "--sensor-noise", "loud"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.endswith("argument --sensor-noise: unknown sensor-noise level 'loud'; levels: "
                        "['none', 'nominal', 'high']")
    args = parser.parse_args(["sim", "evaluate", "--sensor-noise", "high"])
    assert args.sensor_noise == "high"
