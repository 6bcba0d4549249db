# torque_predictor: joint torques for the current grasp (paper Eq. 7), topic + PredictTorques
# service. The parameters, their defaults, ranges and which may change while the node is
# active: tmd_torque/ros/params/torque_predictor.yaml. This file only overrides.
/**/torque_predictor:
  ros__parameters:
    # the shipped torque network of Sec. IV (the launch file's `predictor` argument reads it)
    predictor: network
    # SCHED_FIFO priority of the executor thread, as ros2_control's controller manager: in the
    # running suite on 2 shared cores the compute p99 fell from 5-10 ms to 1.2 ms with it;
    # without the right (CAP_SYS_NICE / an rtprio limit) the node warns and runs normally
    realtime_priority: 50
