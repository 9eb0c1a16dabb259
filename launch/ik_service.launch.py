# Copyright 2025 ik_service developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Start the ik_service node on any robot; `ros2 launch ik_service ik_service.launch.py -s`.

    ros2 launch ik_service ik_service.launch.py                      # the bundled 2-link arm
    ros2 launch ik_service ik_service.launch.py urdf:=/path/to/panda.urdf tip_frame:=panda_hand_tcp
    ros2 launch ik_service ik_service.launch.py params_file:=/path/to/panda.yaml rviz:=true
    ros2 launch ik_service ik_service.launch.py managed:=true   # then: ros2 lifecycle set

The arguments and their precedence are ik_service.ros.launch_arguments' (tested there):
the launch arguments urdf, base_frame and tip_frame beat the params file, which beats the
node's defaults.
"""

import sys

from ament_index_python.packages import get_package_share_directory
from ik_service.ros.launch_arguments import ARGUMENTS, plan_launch
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def _nodes(context):
    """Return the node actions of the resolved arguments."""
    plan = plan_launch({argument.name: LaunchConfiguration(argument.name).perform(context)
                        for argument in ARGUMENTS},
                       get_package_share_directory('ik_service'), sys.stdout.isatty())
    nodes = [Node(package='ik_service', executable=plan.executable, name='ik_service',
                  namespace=plan.namespace, output='screen', emulate_tty=plan.emulate_tty,
                  additional_env=plan.environment, parameters=plan.parameters)]
    if plan.rviz:
        with open(plan.robot_file, encoding='utf-8') as urdf:
            description = urdf.read()
        nodes += [
            Node(package='robot_state_publisher', executable='robot_state_publisher',
                 namespace=plan.namespace, output='screen',
                 parameters=[{'robot_description': description,
                              'use_sim_time': plan.use_sim_time}]),
            # in the node's namespace: the config's topics are relative
            Node(package='rviz2', executable='rviz2', arguments=['-d', plan.rviz_config],
                 namespace=plan.namespace, output='screen',
                 parameters=[{'use_sim_time': plan.use_sim_time}]),
        ]
    return nodes


def generate_launch_description():
    return LaunchDescription(
        [DeclareLaunchArgument(argument.name, default_value=argument.default,
                               description=argument.description) for argument in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
