# Joint torques for the actuated joints of the hand, as produced by one torque predictor.

std_msgs/Header header           # stamp: when the torques were computed; frame_id unused
string[] joint_names             # actuated joint names, same order as effort_nm
float64[] effort_nm              # joint torques (N m), already clamped to the hand's limits
float64 f_g_n                    # magnitude of the gravitational force they were computed for (N)
string predictor                 # which predictor made them: baseline_constant, baseline_scaled, optimizer, network
float64 compute_time_s           # wall time the predictor took (s)
bool clamped                     # true if any torque was clamped to the limits
