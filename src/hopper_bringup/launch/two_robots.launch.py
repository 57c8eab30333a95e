# Generated from hopper_bringup.graph by `python -m hopper_bringup.launch_files`: change
# the graph, not this file (a test checks that the two agree).
"""Two hopper graphs side by side in lockstep, namespaces robot1 and robot2, each with its own
simulated clock.

    ros2 launch hopper_bringup two_robots.launch.py [model:=single]
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration as Var
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def graph(namespace):
    """The graph's processes, its nodes under ``namespace``."""
    return [
        Node(
            package="hopper_sim",
            executable="sim_node",
            name="hopper_sim",
            namespace=namespace,
            parameters=[
                {
                    "model": ParameterValue(Var("model"), value_type=str),
                    "mode": "lockstep",
                    "initial_clearance": Var("clearance"),
                    "sensor_set": "full",
                    "seed": 0,
                    "perturb_every": 0,
                    "control_period": 0.001,
                    "actuation_delay_periods": 0,
                    "rt_priority": 0,
                    "clock_every": 10,
                    "min_subscribers": 1,
                    "min_truth_subscribers": 0,
                }
            ],
            remappings=[("/clock", "clock")],
            output="screen",
        ),
        Node(
            package="hopper_control",
            executable="estimator_node",
            namespace=namespace,
            parameters=[{"use_sim_time": True, "control_period": 0.001}],
            remappings=[("/clock", "clock")],
            output="screen",
        ),
        Node(
            package="hopper_control",
            executable="controller_node",
            namespace=namespace,
            parameters=[
                {
                    "trajectory_dir": ParameterValue(Var("trajectory_dir"), value_type=str),
                    "clearance": Var("clearance"),
                    "use_sim_time": True,
                    "control_period": 0.001,
                    "apex_regulation": True,
                }
            ],
            remappings=[("/clock", "clock")],
            output="screen",
        ),
        Node(
            package="hopper_control",
            executable="monitor_node",
            namespace=namespace,
            parameters=[{"target_clearance": Var("clearance"), "use_sim_time": True}],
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
            *graph("robot1"),
            *graph("robot2"),
        ]
    )
