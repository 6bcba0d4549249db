"""One runtime for every face of the network, and the warm-up before the first real message.

The simulation's torque source, the node's parameter default, the node's options and the CLI
resolve to the same runtime (``network.serving.DEFAULT_RUNTIME``); a bad runtime name is a
one-line error naming the choices; a built predictor has run its runtime and its compiled
contact kernels on a dummy grid of the real shape, keeps nothing of it, and its first real
grid compiles nothing (counters and numba's signature lists, never wall-clock times)."""

from __future__ import annotations

import numpy as np
import pytest

from tmd_torque.network import serving
from tmd_torque.ros import parameters as P
from tmd_torque.torques.options import predictor_options


def test_the_sim_source_the_node_default_and_the_cli_serve_one_runtime():
    from tmd_torque import torques
    from tmd_torque.cli import build_parser

    schema_default = P.load_schema("torque_predictor", True)["network_runtime"].default
    assert schema_default == serving.DEFAULT_RUNTIME
    assert predictor_options("network")["runtime"] == schema_default
    args = build_parser().parse_args(["network", "predict", "g.json", "--f-g", "3"])
    assert args.runtime == schema_default
    source = torques.get_torque_source("network")  # what sim evaluate builds
    assert source.net.runtime_name == schema_default
    node_face = torques.make_predictor("network", **predictor_options("network"))
    assert node_face.fn.net.runtime_name == source.net.runtime_name
    assert type(node_face.fn.net.rt) is type(source.net.rt)


def test_a_bad_runtime_name_is_a_one_line_error():
    spec = P.load_schema("torque_predictor", True)["network_runtime"]
    with pytest.raises(P.ParameterError) as err:
        spec.check("tensorrt")
    assert "\n" not in str(err.value) and "network_runtime" in str(err.value)
    assert "openvino" in str(err.value)
    with pytest.raises(ValueError) as err:
        predictor_options("network", network_runtime="tensorrt")
    assert str(err.value) == ("network runtime must be one of torch, torch_traced, onnxruntime, "
                              "openvino, got 'tensorrt'")
    from tmd_torque.network.runtime import NetworkPredictor

    with pytest.raises(ValueError, match="^network runtime must be one of"):
        NetworkPredictor(runtime="tensorrt")  # refused before the weights are loaded


def _kernel_signatures():
    from tmd_torque.network import contact_kernels as ck

    return {name: len(getattr(ck, name).signatures)
            for name in ("points_and_sums_kernel", "link_features_kernel")}


def test_the_warm_up_runs_the_real_paths_and_the_first_real_grid_compiles_nothing():
    from tmd_torque.network.runtime import NetworkPredictor
    from tmd_torque.perception.sdf_grid import DEFAULT_GRID

    net = NetworkPredictor(runtime=serving.DEFAULT_RUNTIME, warm_up=3)
    assert net.model.uses_contacts  # the shipped weights: the compiled contact kernels run
    assert net.warm_up_runs == 3 and net.encoder_runs == 3
    assert net._z is None and net.featurizer._grid is None  # nothing of the dummy grid kept
    compiled = _kernel_signatures()
    assert all(n >= 1 for n in compiled.values())
    c = DEFAULT_GRID.voxel_centres_m()
    grid = np.clip(np.linalg.norm(c - np.array([0.0, 0.01, 0.15]), axis=-1) - 0.03,
                   -DEFAULT_GRID.truncation_m, DEFAULT_GRID.truncation_m).astype(np.float32)
    pf, q = np.array([0.0, 0.3, -0.95, 0.0, 0.01, 0.15]), np.linspace(0.1, 0.6, 12)
    first = net.predict(grid, pf, q, 3.0, grid_key="real")
    again = net.predict(grid, pf, q + 0.01, 3.0, grid_key="real")
    assert first.encoder_ran and not again.encoder_ran and net.encoder_runs == 4
    assert _kernel_signatures() == compiled  # the real grid and steps compiled nothing new
    # the warm-up changes no result: a predictor without one gives the same torques
    cold = NetworkPredictor(runtime=serving.DEFAULT_RUNTIME, warm_up=0)
    assert cold.warm_up_runs == 0 and cold.encoder_runs == 0
    np.testing.assert_array_equal(cold.predict(grid, pf, q, 3.0, grid_key="real").tau_nm,
                                  first.tau_nm)


def test_the_node_face_warms_up_through_its_own_call_and_the_option_turns_it_off():
    from tmd_torque import torques

    pred = torques.make_predictor("network", **predictor_options("network"))
    net = pred.fn.net
    # the runtime's rounds plus one call through the face (pose features), then forgotten
    assert net.warm_up_runs == serving.WARM_UP_ROUNDS
    assert net.encoder_runs == serving.WARM_UP_ROUNDS + 1
    assert net._z is None and np.isnan(pred.fn.last_compute_s)
    off = torques.make_predictor("network", **predictor_options(
        "network", network_warm_up_rounds=0))
    assert off.fn.net.warm_up_runs == 0 and off.fn.net.encoder_runs == 0
