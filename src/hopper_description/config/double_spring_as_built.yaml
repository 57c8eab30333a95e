# The double-spring hopper as built, against the model in double_spring.yaml: every damping
# 1.5 times, the series spring 10 % softer. With --params double_spring.yaml (the model the
# controllers believe) and --robot-params this file (the robot simulated), the robot's model is
# wrong, as a real robot's is. The rest of the file is double_spring.yaml's.
#
# Double-spring moving-mass hopper (parallel spring between body and mover, series spring below
# the body). SI units (REP-103). Every field of hopper_description.parameters.PARAMETER_TABLE is
# required; the loader rejects unknown fields, NaN and out-of-range values.
#
# The paper gives no parameter values. These are chosen to be physically plausible for the
# robot it describes and to reproduce the shape of its Table I (see the README, "Parameters").
#
# The form of a ROS 2 parameter file: `--ros-args --params-file FILE` gives these values to the
# simulator node and the hardware bridge; the suite's own loaders read the same file.
/**:
  ros__parameters:
    model: double

    # Masses. Total 2.94 kg. The mover carries the forcer (1.5 kg for the S250Q class motor) plus the
    # batteries, motor controller and board (paper, Sec. IV-A), so it is the heaviest part (63 %);
    # the foot is a clamp and a spring end (6 %). The predecessor's 55/31/14 % split had a light
    # mover; here the electronics moved onto the mover.
    m_body: 0.90     # kg, frame and motor shaft (most of the 52 cm height)
    m_mover: 1.85    # kg, forcer 1.5 kg + electronics and battery
    m_foot: 0.185    # kg, lower spring clamp and foot pad
    g: 9.81          # m/s^2

    # Springs: the paper found the best cycle "with the stiffness constants of the two springs
    # being close together"; k_p is 9 % above k_s. The stance of the series spring with the whole
    # robot on it lasts pi*sqrt(2.75 kg / 7400 N/m) ~ 60 ms, the actuated phase length of the paper.
    k_p: 8100.0      # N/m, parallel spring around the motor shaft
    k_s: 6660      # N/m, series (lower) spring

    # Damping, as identified from zero-current drop tests (paper Sec. IV-A); small: a drop from
    # 0.3 m loses about a quarter of its energy per bounce, mostly in the foot impact.
    c_b: 2.25         # N s/m, linear bearings of the body on its rails
    c_p: 7.35         # N s/m, mover bearing and forcer eddy currents
    c_s: 8.4         # N s/m, series spring hysteresis

    # Geometry: 52 cm tall robot; the body reference is the clamp of the lower spring.
    l_leg: 0.12      # m, clamp to foot sole at rest (free length of the lower spring)
    l_mover: 0.10    # m, clamp to mover at the hardstop (visualization only)
    y_stroke: 0.065  # m, mover travel below the hardstop along the shaft
    delta_min: -0.03 # m, extension of the lower spring hanging in flight
    delta_max: 0.10  # m, compression to solid length of the lower spring

    # Motor: Nippon Pulse linear shaft motor, 450 N peak and 75 N continuous (paper Sec. IV-A).
    # The electrical constants are those of a low-resistance winding: the S250Q catalogue winding
    # (59 N/A rms, 15 Ohm line-to-line) makes the paper's 51-58 % electrical efficiency unreachable,
    # so a winding with Kf = Ke = 20 and R = 2.2 Ohm is assumed.
    f_peak: 450.0            # N
    f_continuous: 75.0       # N
    motor_k_force: 20.0      # N/A
    motor_k_emf: 20.0        # V s/m
    motor_resistance: 2.2    # Ohm
    motor_inductance: 0.019  # H, S250Q catalogue
    motor_v_supply: 48.0     # V, 12S battery pack
    motor_thermal_tau: 30.0  # s, winding thermal time constant of a forcer this size

    # Sensors on the mover board (for the hardware bridge and the simulator's quantization).
    enc_body_resolution: 1.0e-5    # m/count, magnetic strip along the rail
    enc_mover_resolution: 1.0e-6   # m/count, linear encoder of the motor
    enc_spring_resolution: 1.0e-5  # m/count, foot-spring deflection sensor
