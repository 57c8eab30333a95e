# Parameters of the simulator node (ROS 2 parameter file):
#   ros2 run hopper_sim sim_node --ros-args --params-file sim_node.yaml \
#     --params-file $(ros2 pkg prefix hopper_description)/share/hopper_description/config/double_spring.yaml
# The robot's own fields (masses, springs, ...) come from the robot file given second.
hopper_sim:
  ros__parameters:
    model: double             # shipped parameter set (parameter_file overrides it)
    parameter_file: ''        # YAML parameter file of the robot
    true_parameter_file: ''   # the robot simulated when it is not the one published ('': the same)
    mode: realtime            # realtime (system time) | lockstep (simulated time on /clock)
    control_period: 0.001     # s
    initial_clearance: 0.3    # m, apex at rest at the start
    sensor_set: full          # full | no_spring | positions
    noise_scale: 1.0          # sensor noise multiplier
    quantize: true            # positions to encoder counts
    seed: 0
    watchdog_timeout: 0.015   # s, real time: zero force without commands
    resend_timeout: 0.05      # s, lockstep: republish the state if no command came
    perturb_every: 0          # apexes between kicks, 0: never
    perturb_size: 0.005       # m
    actuation_delay_periods: 0  # the answer to sample k acts from period k + this (lockstep: pipelined)
    clock_every: 1            # lockstep: /clock every n-th sample
    min_subscribers: 1        # lockstep starts once this many listen on joint_states
    min_truth_subscribers: 0  # ... and this many on ground_truth
    rt_priority: 0            # SCHED_FIFO priority of the loop thread, 0: none
    rt_cpu: -1                # CPU of the loop thread, -1: any
