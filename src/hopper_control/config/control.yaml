# Parameters of the estimator, controller and monitor nodes (ROS 2 parameter file):
#   ros2 run hopper_control controller_node --ros-args --params-file control.yaml
# With the lockstep simulator add -p use_sim_time:=true to every node.
hopper_estimator:
  ros__parameters:
    control_period: 0.001     # s
    pos_std_scale: 1.0        # measurement noise model multipliers
    vel_std_scale: 1.0
    accel_std: 2.0            # m/s^2, process noise
    stay_prob: 0.98           # prior of staying in the domain per period
    min_dwell: 1              # periods before a domain switch
hopper_controller:
  ros__parameters:
    clearance: 0.3            # m, target foot clearance (settable at run time)
    control_period: 0.001     # s
    kp: 0.0                   # N/m, PD on the mover (0: open-loop playback)
    kd: 0.0                   # N s/m
    hop_state_timeout: 0.05   # s, safe stop without hop_state
    actuation_delay: 0.0      # s, sample to the period the command acts in
    mode: playback            # playback | zero (drop tests)
    trajectory_dir: ''        # '': $ROS_HOME/hopper/trajectories (where optimize writes)
    apex_regulation: false    # scale each stance's force to hold the apex at the target
    apex_gain: 1.0            # apex regulator: fraction of the apex error corrected per hop
    apex_integral_gain: 0.7   # apex regulator: fraction of the apex error integrated per hop
    scale_min: 0.5            # smallest scale of the stance force
    scale_max: 3.0            # largest scale (the motor's peak force bounds it too)
    lock_pulse_force: 0.0     # N, a pulse that locks the mover after the stance (0: none)
    lock_pulse_duration: 0.0  # s
hopper_monitor:
  ros__parameters:
    target_clearance: 0.3     # m
    section: z_b
    window: 12                # apexes in the fit
    min_spread: 0.0002        # m, excitation needed for a valid estimate
    warn_modulus: 0.9
    max_standard_error: 0.1   # standard error of the Jacobian for a valid fit
