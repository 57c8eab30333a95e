# What the apex regulator did at one apex (topic regulator, reliable), from the controller: the
# stance force of the next hop is the optimal one times stance_force_scale.
std_msgs/Header header        # stamp: the sample at which the apex was detected
uint32 hop_index              # the phase estimator's hop index at that apex
bool active                   # false: the stance plays unscaled (regulation off, or the hop
                              # leaves its mover no stroke to regulate with)
float64 apex_clearance        # [m] foot clearance at the apex, as estimated
float64 target_clearance      # [m] target of the hop that made this apex
float64 integral_before       # the regulator's integral part before this apex (dimensionless)
float64 integral              # the integral part after it
float64 stance_force_scale    # the next stance's scale of the optimal force (dimensionless)
