# torque_predictor: joint torques for the current grasp (paper Eq. 7), topic + PredictTorques service.
torque_predictor:
  ros__parameters:
    # network (the shipped torque network of Sec. IV on the voxelizer's SdfGrid; the default
    # since weights ship) | network_observed (same node face) | baseline_constant |
    # baseline_scaled (paper Sec. V-A) | optimizer (needs object_spec): tmd_torque.torques registry.
    predictor: network
    # the network's encoder runtime (the head runs as runtime.SplitHead in numpy). Measured with
    # bench/bench_network.py on the shipped cpu-contact net (one thread; docs/EVALUATION.md,
    # "Latency"), openvino is NOT the fastest: full-forward p99 2.43 ms against onnxruntime
    # 1.99, torch traced 1.79 (deprecated tracing API) and eager 2.96; the node's path with it
    # (encoder once per grid) is 1.50 / 1.77 ms p50 / p99 for a step that meets a new grid and
    # 0.41 / 0.56 ms on the cached grid. By the full-forward numbers onnxruntime would be faster;
    # the encoder alone was not timed per runtime, so the default stays.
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
