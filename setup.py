"""ament_python build of the ik_service package."""

from glob import glob

from setuptools import find_packages, setup

package_name = 'ik_service'

setup(
    name=package_name,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages',
            ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml']),
        ('share/' + package_name + '/config', glob('config/*')),
        ('share/' + package_name + '/launch', glob('launch/*.launch.py')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='ik_service developers',
    maintainer_email='ik_service@example.com',
    description='Inverse kinematics as a ROS 2 service (Pinocchio + numpy).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'ik_node = ik_service.ros.node:main',
            'ik_client = ik_service.ros.client:main',
        ],
    },
)
