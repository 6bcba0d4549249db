# torque_predictor: joint torques for the current grasp (paper Eq. 7), topic + PredictTorques service.
torque_predictor:
  ros__parameters:
    # baseline_constant | baseline_scaled (paper Sec. V-A); more register as they land.
    predictor: baseline_scaled
    # gravity_ramp: F_g from the ramp estimate (unknown mass, Sec. V-D); parameter: f_g_n below.
    f_g_source: gravity_ramp
    f_g_n: 0.0
    publish_rate_hz: 50.0
    max_input_age_s: 0.1
    max_ramp_age_s: 0.5
