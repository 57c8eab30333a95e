# Parameters of the hardware bridge (ROS 2 parameter file):
#   ros2 run hopper_hardware bridge_node --ros-args --params-file bridge.yaml \
#     -p key_file:=/etc/hopper/link.key
# then `ros2 lifecycle set /hopper_bridge configure` and `... activate`.
hopper_bridge:
  ros__parameters:
    model: double
    parameter_file: ''        # the robot's parameter YAML ('': the model's defaults)
    key_file: ''              # link key file (64 hex digits, mode 0600; never the key itself)
    insecure: false           # run without a link key: frames authenticate nothing
    autostart: false          # configure and activate at start
    rt_priority: 0            # SCHED_FIFO priority of the receive thread, 0: none
    peer_host: 127.0.0.1      # the board
    peer_port: 27000
    local_host: 127.0.0.1     # bind address of the bridge
    local_port: 27001
    watchdog_timeout: 0.015   # s
    link_timeout: 0.05        # s, no sensor frame: link lost, driver disabled
    spring_sensor: true
    actuation_delay_periods: 2
    control_period: 0.001     # s, the board's sample period
