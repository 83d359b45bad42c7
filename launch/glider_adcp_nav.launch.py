"""Start the onboard graph of one glider.

    ros2 launch glider_adcp_nav glider_adcp_nav.launch.py namespace:=sg171
    ros2 launch glider_adcp_nav glider_adcp_nav.launch.py namespace:=sg171 \
        one_process:=true estimator_params:=/path/estimator.yaml

Arguments: `namespace` (the glider: every topic under it, /diagnostics' hardware_id),
`estimator_params` / `postdive_params` (parameter files; default: the installed
config/*.yaml), `use_sim_time` (replays publishing /clock), `start_estimator`,
`start_postdive` (which nodes), `one_process` (both nodes in one onboard_node process,
for a small backseat computer). Topics and parameters: docs/topics.md, config/*.yaml.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription

PACKAGE = "glider_adcp_nav"


def generate_launch_description():
    config = os.path.join(get_package_share_directory(PACKAGE), "config")
    namespace = LaunchConfiguration("namespace")
    use_sim_time = LaunchConfiguration("use_sim_time")
    estimator_params = LaunchConfiguration("estimator_params")
    postdive_params = LaunchConfiguration("postdive_params")
    one_process = LaunchConfiguration("one_process")
    start_estimator = LaunchConfiguration("start_estimator")
    start_postdive = LaunchConfiguration("start_postdive")
    separate = PythonExpression(["'", one_process, "' != 'true'"])
    sim_time = {"use_sim_time": use_sim_time}
    return LaunchDescription([
        DeclareLaunchArgument("namespace", default_value="",
                              description="the glider's namespace, e.g. sg171"),
        DeclareLaunchArgument("estimator_params",
                              default_value=os.path.join(config, "estimator.yaml"),
                              description="estimator_node parameter file"),
        DeclareLaunchArgument("postdive_params",
                              default_value=os.path.join(config, "postdive.yaml"),
                              description="postdive_node parameter file"),
        DeclareLaunchArgument("use_sim_time", default_value="false",
                              description="follow /clock (bag replays)"),
        DeclareLaunchArgument("start_estimator", default_value="true",
                              description="start the onboard sliding-window estimator"),
        DeclareLaunchArgument("start_postdive", default_value="true",
                              description="start the post-dive solver"),
        DeclareLaunchArgument("one_process", default_value="false",
                              description="run both nodes in one onboard_node process"),
        Node(package=PACKAGE, executable="estimator_node", name="estimator",
             namespace=namespace, parameters=[estimator_params, sim_time], output="screen",
             condition=IfCondition(PythonExpression(
                 [separate, " and '", start_estimator, "' == 'true'"]))),
        Node(package=PACKAGE, executable="postdive_node", name="postdive",
             namespace=namespace, parameters=[postdive_params, sim_time], output="screen",
             condition=IfCondition(PythonExpression(
                 [separate, " and '", start_postdive, "' == 'true'"]))),
        Node(package=PACKAGE, executable="onboard_node", namespace=namespace,
             parameters=[estimator_params, postdive_params, sim_time], output="screen",
             condition=IfCondition(one_process)),
    ])
