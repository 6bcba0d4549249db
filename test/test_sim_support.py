"""The support a grasp was planned on travels with it: the sampler records a pedestal in
``meta["sim_support"]`` (``sim.settings.support_meta``) and the evaluation closes the grasp on
that support (``sim.settings.support_settings``, ``sim evaluate`` / ``run`` / ``sweep``)."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from tmd_torque.grasps.format import Grasp, grasps_from_json, grasps_to_json
from tmd_torque.sim.settings import PEDESTAL_KEYS, SimSettings, support_meta, support_settings


def _grasp(meta: dict) -> Grasp:
    return Grasp(object_spec="box:0.05,0.05,0.05", p_object_hand_m=np.array([0.0, 0.0, 0.3]),
                 quat_xyzw_object_hand=np.array([0.0, 0.0, 0.0, 1.0]), q_rad=np.zeros(12),
                 approach_dir_object=np.array([0.0, 0.0, -1.0]), group=0, score=0.0,
                 score_kind="test", meta=meta)


PED = {"pedestal_rim_m": 0.016, "pedestal_max_frac": 0.4, "pedestal_min_half_m": 0.003}


def test_support_meta_only_for_a_pedestal():
    assert support_meta(SimSettings()) is None
    st = SimSettings(**PED)
    m = support_meta(st)
    # independent: the three pedestal fields of the dataclass, by name
    assert m == {k: getattr(st, k) for k in ("pedestal_rim_m", "pedestal_max_frac",
                                             "pedestal_min_half_m")}
    assert set(m) == set(PEDESTAL_KEYS)
    with pytest.raises(ValueError):
        support_meta({"pedestal_rim_m": 0.01})


def test_support_settings_takes_the_recorded_pedestal_and_survives_the_file():
    base = SimSettings(hold_time_s=0.7)
    # table grasps (nothing recorded) keep the settings as they are
    assert support_settings([_grasp({}), _grasp({})], base) == base
    # a file round trip keeps the record; the evaluation settings get the pedestal, the rest
    # of the settings unchanged
    gs = grasps_from_json(grasps_to_json([_grasp({"sim_support": dict(PED)})] * 2))
    st = support_settings(gs, base)
    assert (st.pedestal_rim_m, st.pedestal_max_frac, st.pedestal_min_half_m) == (0.016, 0.4, 0.003)
    assert st.hold_time_s == 0.7
    assert support_settings(gs, base, 0.016) == st  # an agreeing override
    # grasps without a record: the override sets the pedestal (defaults for the other keys)
    st2 = support_settings([_grasp({})], base, 0.02)
    assert st2.pedestal_rim_m == 0.02 and st2.pedestal_max_frac == SimSettings().pedestal_max_frac
    assert support_settings([_grasp({})], base, 0.0) == base
    assert support_settings([], base) == base


@pytest.mark.parametrize("grasps, rim, msg", [
    ([_grasp({}), _grasp({"sim_support": dict(PED)})], None, "different supports"),
    ([_grasp({"sim_support": dict(PED)})], 0.02, "disagrees"),
    ([_grasp({"sim_support": dict(PED)})], 0.0, "disagrees"),
    ([_grasp({})], math.nan, "finite"),
    ([_grasp({})], -0.01, ">= 0"),
    ([_grasp({})], True, "finite"),
    ([_grasp({"sim_support": {"pedestal_rim_m": 0.01}})], None, "sim_support"),
    ([_grasp({"sim_support": {**PED, "pedestal_rim_m": -0.01}})], None, "sim_support"),
    ([_grasp({"sim_support": {**PED, "pedestal_max_frac": "x"}})], None, "sim_support"),
])
def test_support_settings_rejects_bad_input_in_one_line(grasps, rim, msg):
    with pytest.raises(ValueError, match=msg) as exc:
        support_settings(grasps, SimSettings(), rim)
    assert "\n" not in str(exc.value)


def test_the_sampler_records_its_pedestal():
    from tmd_torque.grasps.sampler import SamplerConfig, sample_grasp_set
    from tmd_torque.objects import load_object

    obj = load_object("rod:0.011,0.19")
    st = SimSettings(pedestal_rim_m=0.016)
    cfg = SamplerConfig(grasp_types=("precision",), pinch_roll_search=True,
                        pinch_through_com=True, sim_settings=st, fg_max_time_s=None)
    grasps, _ = sample_grasp_set(obj, np.random.default_rng(3), 12, config=cfg)
    assert grasps, "the rod on a pedestal gets pinch grasps (section 16)"
    for g in grasps:
        assert g.meta["sim_support"] == support_meta(st)
    assert support_settings(grasps, SimSettings()) == st
    # on the table nothing is recorded (the default grasp files are unchanged)
    cfg_t = SamplerConfig(grasp_types=("precision",), fg_max_time_s=None, min_fg_max_n=0.0)
    gt, _ = sample_grasp_set(obj, np.random.default_rng(3), 4, config=cfg_t)
    assert all("sim_support" not in g.meta for g in gt)


def test_cli_parses_the_pedestal_option():
    from tmd_torque.sim import cli

    ap = argparse.ArgumentParser()
    cli.add_parser(ap.add_subparsers(dest="cmd"))
    a = ap.parse_args(["sim", "evaluate", "--grasps", "x.json", "--pedestal-rim-m", "0.016"])
    assert a.pedestal_rim_m == 0.016
    a = ap.parse_args(["sim", "run", "x.json", "--torques", "optimizer", "--f-g", "1"])
    assert a.pedestal_rim_m is None
