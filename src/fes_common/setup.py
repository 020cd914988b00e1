"""Install fes_common (ament_python): the package, its marker, manifest, DDS profiles."""

import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'fes_common'

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
        (f'share/{PACKAGE_NAME}/config/dds', sorted(glob.glob('../../config/dds/*.xml'))),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FES ROS maintainers',
    maintainer_email='maintainers@fes-ros.org',
    description='Shared rclpy helpers of the FES stack (discovery, QoS, parameters, tests).',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
        ],
    },
)
