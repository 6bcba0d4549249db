# torque_predictor: joint torques for the current grasp (paper Eq. 7), topic + PredictTorques service.
/**/torque_predictor:
  ros__parameters:
    # network (the shipped torque network of Sec. IV on the voxelizer's SdfGrid; the default
    # since weights ship) | network_observed (same node face) | baseline_constant |
    # baseline_scaled (paper Sec. V-A) | optimizer (needs object_spec): tmd_torque.torques registry.
    predictor: network
    # the network's encoder runtime (the head runs as runtime.SplitHead in numpy): openvino had
    # the lowest full-forward p99 on this 2-core CPU in bench/bench_network.py (1.68 ms vs
    # onnxruntime 2.85, torch traced 1.44 but deprecated tracing API, eager 6.14; README)
    network_runtime: openvino
    # SCHED_FIFO priority of the executor thread (0: off), as ros2_control's controller manager:
    # in the running suite on 2 shared cores the compute p99 fell from 5-10 ms to 1.2 ms with it;
    # without the right (CAP_SYS_NICE / an rtprio limit) the node warns and runs normally
    realtime_priority: 50
    # gravity_ramp: F_g from the ramp estimate (unknown mass, Sec. V-D); parameter: f_g_n below.
    f_g_source: gravity_ramp
    f_g_n: 0.0
    publish_rate_hz: 50.0
    max_input_age_s: 0.1
    max_ramp_age_s: 0.5
