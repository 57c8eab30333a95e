# One hop, closed by the phase estimator at its apex (topic hops): the apex and what the motor
# did since the previous apex. The Poincare monitor reads this, once per hop, instead of the
# 1 kHz hop_state.
std_msgs/Header header   # stamp: time of the apex
HopState state           # the estimate at the apex
float64 peak_force       # [N] largest |motor force| since the previous apex
float64 mechanical_work  # [J] motor work, the sum of |u y'| dt over the periods since then
