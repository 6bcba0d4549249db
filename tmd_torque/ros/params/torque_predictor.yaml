# torque_predictor (tmd_torque.ros.torque_predictor_node): joint torques for the current grasp
# (paper Eq. 7). A managed node: parameters without read_only/dynamic are set while
# unconfigured or inactive and read at configure. Format: tmd_torque/ros/parameters.py.
torque_predictor:
  predictor:
    type: string
    default_value: network
    description: >-
      the torque predictor (tmd_torque.torques registry): network (the shipped torque network
      of Sec. IV on the voxelizer's SdfGrid), network_observed, baseline_constant,
      baseline_scaled (Sec. V-A), optimizer (needs object_spec)
    validation:
      one_of<>: "tmd_torque.torques.registry:available"
  object_spec:
    type: string
    default_value: ""
    description: >-
      the known object, for predictors that need it (optimizer): a tmd_torque.objects spec,
      e.g. ycb:006_mustard_bottle
  network_weights:
    type: string
    default_value: ""
    description: >-
      network predictors: weights base path (.safetensors + .json card); empty: the weights
      shipped in tmd_torque/network/weights
  network_runtime:
    type: string
    default_value: "tmd_torque.network.serving:DEFAULT_RUNTIME"
    default_from: true
    description: >-
      network predictors: the encoder's inference runtime (tmd_torque.network.serving.RUNTIMES;
      the head runs as runtime.SplitHead in numpy); default: serving.DEFAULT_RUNTIME, the one
      the simulation evaluates, chosen by bench/bench_network.py --node-path
    validation:
      one_of<>: "tmd_torque.network.serving:RUNTIMES"
  network_warm_up_rounds:
    type: int
    default_value: "tmd_torque.network.serving:WARM_UP_ROUNDS"
    default_from: true
    description: >-
      network predictors: warm-up rounds at configure (a new dummy grid of the real shape and a
      step on it, each: the runtime's first inferences happen before the node activates, not
      in its first messages); 0: none (for comparison)
    validation:
      bounds<>: WARM_UP_ROUNDS
  f_g_source:
    type: string
    default_value: gravity_ramp
    description: >-
      where F_g comes from: gravity_ramp (the ramp's estimate, unknown mass, Sec. V-D) or
      parameter (f_g_n, known mass)
    validation:
      one_of<>: [gravity_ramp, parameter]
  f_g_n:
    type: double
    default_value: 0.0
    description: F_g (N) when f_g_source is parameter
    validation:
      bounds<>: PARAMETER_FORCE_N
    dynamic: true
  publish_rate_hz:
    type: double
    default_value: 50.0
    description: rate of the torques topic (Hz)
    validation:
      bounds<>: RATE_HZ
    dynamic: true
  max_input_age_s:
    type: double
    default_value: 0.1
    description: joint states and hand poses older than this are not used (s)
    validation:
      bounds<>: INPUT_AGE_S
    dynamic: true
  max_ramp_age_s:
    type: double
    default_value: 0.5
    description: a gravity_ramp estimate older than this is not used (s)
    validation:
      bounds<>: INPUT_AGE_S
    dynamic: true
  # read-only: the scheduling of the executor thread is set once, at the end of the first configure
  realtime_priority:
    type: int
    default_value: 0
    description: >-
      0: normal scheduling; 1-99: the executor thread runs SCHED_FIFO at this priority, as
      ros2_control's controller manager (needs CAP_SYS_NICE or an rtprio limit; else a warning)
    validation:
      bounds<>: REALTIME_PRIORITY
    read_only: true
  object_frame: {shared: true}
  hand_frame: {shared: true}
  pin_publishers:
    type: bool
    default_value: true
    description: >-
      take joint_states, hand_pose, gravity_ramp and sdf_grid only from the publisher pinned on
      each topic (tmd_torque.ros.pinning; the pins are made at configure)
  service_time_share:
    type: double
    default_value: 0.5
    description: >-
      share of the wall time predict_torques may compute; a request over this budget answers
      success=false busy at once (read at configure)
    validation:
      bounds<>: SERVICE_TIME_SHARE
