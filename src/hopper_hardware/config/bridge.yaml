# Parameters of the hardware bridge (ROS 2 parameter file):
#   ros2 run hopper_hardware bridge_node --ros-args --params-file bridge.yaml \
#     -p key_file:=/etc/hopper/link.key
# then `ros2 lifecycle set /hopper_bridge configure` and `... activate`.
hopper_bridge:
  ros__parameters:
    model: double
    peer_host: 127.0.0.1      # the board
    peer_port: 27000
    local_host: 127.0.0.1     # bind address of the bridge
    local_port: 27001
    watchdog_timeout: 0.015   # s
    link_timeout: 0.05        # s, no sensor frame: link lost, driver disabled
    spring_sensor: true
    actuation_delay_periods: 2
    control_period: 0.001     # s, the board's sample period
