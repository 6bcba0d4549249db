# State of the gravity-estimate ramp for objects of unknown mass (paper Sec. V-D): F_g starts small
# and rises at a fixed rate while the object has not lifted; once a lift is detected it stops rising.

uint8 STATE_IDLE=0               # no grasp yet: estimate held at its start value
uint8 STATE_RAMPING=1            # estimate rising at rate_n_per_s
uint8 STATE_LIFTED=2             # lift detected: estimate frozen
uint8 STATE_SATURATED=3          # reached f_g_max_n without a lift: estimate frozen at the maximum

std_msgs/Header header           # stamp: time of this estimate
uint8 state                      # one of the STATE_* constants
float64 f_g_estimate_n           # current estimate of the gravitational force (N); also the arm's lifting force
float64 f_g_start_n              # start value of the ramp (N)
float64 f_g_max_n                # the ramp never exceeds this (N)
float64 rate_n_per_s             # ramp rate (N/s)
float64 lift_height_m            # measured lift of the object/hand since the ramp started (m), NaN if unknown
string reason                    # why the state last changed (free text)
