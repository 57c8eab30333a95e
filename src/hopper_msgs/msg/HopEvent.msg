# A discrete event of the hybrid cycle, detected by the phase estimator (topic hop_events).
uint8 TOUCHDOWN=1   # foot reaches the ground (flight -> stance, plastic impact)
uint8 LIFTOFF=2     # ground force reaches zero (stance -> flight)
uint8 UNLOCK=3      # mover leaves its hardstop (hardstop force would turn tensile)
uint8 LOCK=4        # mover returns to its hardstop (plastic impact)
uint8 APEX=5        # top of flight: total vertical momentum crosses zero going down
uint8 BOTTOM_STRIKE=6   # mover reaches the lower end of its travel (plastic impact)
uint8 BOTTOM_RELEASE=7  # mover leaves the lower end of its travel
uint8 PERTURBATION=8    # the simulator kicked the state (ground_truth/events only)

std_msgs/Header header   # stamp: time of the event
uint8 event              # one of the constants above
uint32 hop_index         # hop count after the event (a touchdown increments it)
uint8 domain_before      # HopState.DOMAIN_* before the event
uint8 domain_after       # HopState.DOMAIN_* after the event
HopState state           # state at the event (post-impact velocities for impacts)
