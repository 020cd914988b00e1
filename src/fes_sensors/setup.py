"""Install fes_sensors (ament_python): the package, its marker, manifest and executables."""

import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'fes_sensors'
# The parts of the repository's config/ this package installs (fes_common.config finds them).
CONFIG_KINDS = ('sensors',)

setup(
    name=PACKAGE_NAME,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE_NAME]),
        ('share/' + PACKAGE_NAME, ['package.xml']),
    ] + [
        (f'share/{PACKAGE_NAME}/config/{kind}', sorted(glob.glob(f'../../config/{kind}/*.yaml')))
        for kind in CONFIG_KINDS
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='FES ROS maintainers',
    maintainer_email='maintainers@fes-ros.org',
    description='Goniometer, insole, gyroscope and handle-force nodes with health checks.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'goniometer = fes_sensors.goniometer_node:main',
            'insole = fes_sensors.insole_node:main',
            'gyro = fes_sensors.gyro_node:main',
            'handle = fes_sensors.handle_node:main',
            'board_emulator = fes_sensors.board_emulator_node:main',
        ],
    },
)
