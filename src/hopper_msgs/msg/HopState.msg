# Hybrid state of the hopper: what the phase estimator believes (topic hop_state) or what the
# simulator knows (topic ground_truth). Coordinates q = (z_b, y, delta), REP-103 SI units.
#   z_b   body height above the ground                                              [m]
#   y     deflection of the upper (parallel) spring, >0 mover below its hardstop    [m]
#   delta deflection of the lower (series) spring, >0 leg compressed                [m]

# Hybrid domains (paper Fig. 3). Values equal the paper's domain numbers; 5 and 6 are the
# mover's lower end of travel, which the paper's cycles never reach.
uint8 DOMAIN_UNKNOWN=0
uint8 DOMAIN_FLIGHT_LOCKED=1   # D1: foot in the air, mover on its hardstop (y = 0)
uint8 DOMAIN_FLIGHT_FREE=2     # D2: foot in the air, mover free
uint8 DOMAIN_STANCE_FREE=3     # D3: foot on the ground, mover free
uint8 DOMAIN_STANCE_LOCKED=4   # D4: foot on the ground, mover on its hardstop
uint8 DOMAIN_FLIGHT_BOTTOM=5   # foot in the air, mover at the lower end of its travel
uint8 DOMAIN_STANCE_BOTTOM=6   # foot on the ground, mover at the lower end of its travel

std_msgs/Header header         # stamp: time of the sample the state belongs to
uint8 domain                   # one of DOMAIN_*
float32 domain_confidence      # [0, 1]; 1 for ground truth
uint32 hop_index               # number of touchdowns since start (0 before the first)
float64 time_since_touchdown   # [s] since the latest touchdown; NaN before the first one
float64 time_to_touchdown      # [s] predicted until the next touchdown (in flight, from the
                               # flight's exact flow); NaN in stance or beyond a few periods
float64[3] q                   # [m] (z_b, y, delta)
float64[3] qd                  # [m/s] time derivatives of q
float64 foot_height            # [m] foot above the ground (0 in stance)
float64 ground_force           # [N] normal force of the ground on the foot (0 in flight)
float64 hardstop_force         # [N] force of the hardstop (>0 down) or of the lower end (<0)
float64 energy                 # [J] total mechanical energy (kinetic + gravity + springs)
float64 actuator_force         # [N] motor force on the mover acting during this sample
