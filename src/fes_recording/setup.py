"""Install fes_recording (ament_python): the package, its marker, manifest and executables."""

from setuptools import find_packages, setup

PACKAGE_NAME = 'fes_recording'

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FES ROS maintainers',
    maintainer_email='maintainers@fes-ros.org',
    description='Session recording to MCAP, bag player, recovery and replay.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'recorder = fes_recording.recorder_node:main',
            'bag_player = fes_recording.bag_player_node:main',
        ],
    },
)
