# The robot's model parameters (topic robot_parameters, reliable + transient local).
# Field names equal the names of the parameter table in hopper_description.parameters.
string model              # "double" (parallel + series spring) or "single" (series only)
string parameter_hash     # sha256 of the canonical parameter set (first 16 hex digits)
string source             # file the set was loaded from, or "defaults"

float64 m_body            # [kg] body mass (frame, motor shaft)
float64 m_mover           # [kg] mover mass (forcer, electronics, battery)
float64 m_foot            # [kg] foot mass (below the series spring)
float64 g                 # [m/s^2] gravitational acceleration
float64 k_p               # [N/m] stiffness of the parallel (upper) spring, 0 for "single"
float64 k_s               # [N/m] stiffness of the series (lower) spring
float64 c_b               # [N s/m] damping of the body's vertical motion (rails)
float64 c_p               # [N s/m] damping between mover and body
float64 c_s               # [N s/m] damping of the series spring
float64 l_leg             # [m] body reference to foot sole at delta = 0
float64 l_mover           # [m] body reference to mover at y = 0 (visualization only)
float64 y_stroke          # [m] mover travel below the hardstop (y in [0, y_stroke])
float64 delta_min         # [m] lower spring: largest extension (negative)
float64 delta_max         # [m] lower spring: largest compression (solid length)
float64 f_peak            # [N] motor peak force
float64 f_continuous      # [N] motor continuous force rating
float64 motor_k_force     # [N/A] motor force constant
float64 motor_k_emf       # [V s/m] motor back-EMF constant
float64 motor_resistance  # [Ohm] winding resistance
float64 motor_inductance  # [H] winding inductance
float64 motor_v_supply    # [V] supply voltage of the motor driver
float64 motor_thermal_tau # [s] thermal time constant of the winding (I^2 t model)
float64 enc_body_resolution    # [m/count] body height encoder
float64 enc_mover_resolution   # [m/count] mover position encoder
float64 enc_spring_resolution  # [m/count] series spring deflection sensor
