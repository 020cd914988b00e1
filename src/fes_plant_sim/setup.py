"""Install fes_plant_sim (ament_python): the package, its marker, manifest and executables."""

import glob

from setuptools import find_packages, setup

PACKAGE_NAME = 'fes_plant_sim'
# The parts of the repository's config/ this package installs (fes_common.config finds them).
CONFIG_KINDS = ('patients',)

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
    description='Pinocchio patient model with FES-driven muscles, plant node, batch API.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'plant = fes_plant_sim.plant_node:main',
            'paper000_kinematics = fes_plant_sim.kinematics000_report:main',
        ],
    },
)
