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
Start the ik_service node with its YAML parameters.

Launch arguments: `urdf`, the path to a URDF file (by default the bundled
2-link arm, config/two_link.urdf), and `params_file`, the YAML parameter file
(by default the installed config/ik_service.yaml), e.g.

    ros2 launch ik_service ik_service.launch.py urdf:=/path/to/robot.urdf
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue


def generate_launch_description():
    share = get_package_share_directory('ik_service')
    default_params = os.path.join(share, 'config', 'ik_service.yaml')
    default_urdf = os.path.join(share, 'config', 'two_link.urdf')
    return LaunchDescription([
        DeclareLaunchArgument(
            'urdf', default_value=default_urdf,
            description='Path to the URDF file of the robot.'),
        DeclareLaunchArgument(
            'params_file', default_value=default_params,
            description='YAML parameter file of the ik_service node.'),
        Node(
            package='ik_service',
            executable='ik_node',
            name='ik_service',
            output='screen',
            emulate_tty=True,
            parameters=[
                LaunchConfiguration('params_file'),
                {'robot_description_file': ParameterValue(
                    LaunchConfiguration('urdf'), value_type=str)},
            ],
        ),
    ])
