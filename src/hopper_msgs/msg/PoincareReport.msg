# Return-map (Poincare) analysis from measured hops (topic poincare, reliable + transient local).
# Section: apex, defined as the instant the total vertical momentum crosses zero in flight.
std_msgs/Header header
uint32 hop_index             # hop whose apex produced this report
string[] section_names       # names of the section coordinates, e.g. ["z_b", "y", "delta", ...]
float64[] section_state      # section state at this apex (SI units per name)
float64[] fixed_point        # estimated fixed point of the return map
float64[] jacobian           # estimated Jacobian of the return map, row-major n x n
float64[] eigenvalues_real   # real parts of the Jacobian's eigenvalues
float64[] eigenvalues_imag   # imaginary parts
float64 max_modulus          # max |lambda|; < 1 means locally asymptotically stable
bool estimate_valid          # false while too few, ill-conditioned or noise-dominated samples
float64 condition_number     # of the least-squares regressor
float64 standard_error       # largest standard error of the spread-scaled Jacobian's entries
uint32 samples_used          # apex-to-apex pairs in the estimate
float64 apex_height          # [m] body height z_b at this apex
float64 apex_clearance       # [m] foot height at this apex
float64 target_clearance     # [m] target foot clearance
float64 apex_error           # [m] apex_clearance - target_clearance
float64 energy               # [J] mechanical energy at this apex
float64 energy_change        # [J] energy at this apex minus at the previous one
float64 peak_force           # [N] peak |actuator force| during the hop ending here
float64 mechanical_work      # [J] integral of |u ydot| dt over the hop
