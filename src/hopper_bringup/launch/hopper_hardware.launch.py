# Generated from hopper_bringup.graph by `python -m hopper_bringup.launch_files`: change
# the graph, not this file (a test checks that the two agree).
"""The hopper on its board, in real time: the board emulator (or a real board), the control-loop
host (hardware bridge, phase estimator and controller in one process) and the Poincaré monitor
(the bringup's --backend hardware graph).

    ros2 launch hopper_bringup hopper_hardware.launch.py key_file:=/path/link.key
        [emulate:=false board_host:=192.168.1.20]
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration as Var
from launch_ros.actions import Node
from launch_ros.substitutions import ExecutableInPackage


def graph(namespace):
    """The graph's processes, its nodes under ``namespace``."""
    return [
        ExecuteProcess(
            cmd=[
                ExecutableInPackage("hardware_emulator", "hopper_hardware"),
                "--model",
                Var("model"),
                "--port",
                Var("board_port"),
                "--bridge-port",
                Var("bridge_port"),
                "--clearance",
                Var("clearance"),
                "--seed",
                "0",
                "--period",
                "0.001",
                "--hold-until-enabled",
                "--key-file",
                Var("key_file"),
                "--rt-priority",
                "60",
            ],
            output="screen",
            condition=IfCondition(Var("emulate")),
        ),
        Node(
            package="hopper_bringup",
            executable="composed",
            namespace=namespace,
            arguments=[
                "--config",
                [
                    '{"robot": {"model": "',
                    Var("model"),
                    '", "peer_host": "',
                    Var("board_host"),
                    '", "peer_port": ',
                    Var("board_port"),
                    ', "local_port": ',
                    Var("bridge_port"),
                    ', "actuation_delay_periods": 3, "control_period": 0.001, "rt_pri',
                    'ority": 50, "key_file": "',
                    Var("key_file"),
                    '", "autostart": true}, "estimator": {"use_sim_time": false, "con',
                    'trol_period": 0.001}, "controller": {"trajectory_dir": "',
                    Var("trajectory_dir"),
                    '", "clearance": ',
                    Var("clearance"),
                    ', "use_sim_time": false, "control_period": 0.001, "apex_regulati',
                    'on": true, "actuation_delay": 0.003}}',
                ],
                "--backend",
                "hardware",
                "--chain",
            ],
            remappings=[("/clock", "clock")],
            output="screen",
        ),
        Node(
            package="hopper_control",
            executable="monitor_node",
            namespace=namespace,
            parameters=[{"target_clearance": Var("clearance"), "use_sim_time": False}],
            remappings=[("/clock", "clock")],
            output="screen",
        ),
    ]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "model",
                default_value="double",
                description="the robot's parameter set: double | single",
            ),
            DeclareLaunchArgument(
                "clearance",
                default_value="0.3",
                description="target foot clearance [m] (its trajectory file must exist)",
            ),
            DeclareLaunchArgument(
                "trajectory_dir",
                default_value="",
                description="trajectory files ('': $ROS_HOME/hopper/trajectories)",
            ),
            DeclareLaunchArgument(
                "namespace",
                default_value="",
                description="the graph's namespace (its nodes, topics and clock)",
            ),
            DeclareLaunchArgument(
                "key_file", description="the link key file (64 hex digits, mode 0600)"
            ),
            DeclareLaunchArgument(
                "emulate",
                default_value="true",
                description="start the board emulator (false: a real board)",
            ),
            DeclareLaunchArgument(
                "board_host", default_value="127.0.0.1", description="the board's IPv4 address"
            ),
            DeclareLaunchArgument(
                "board_port", default_value="27000", description="the board's UDP port"
            ),
            DeclareLaunchArgument(
                "bridge_port", default_value="27001", description="the bridge's UDP port"
            ),
            *graph(Var("namespace")),
        ]
    )
